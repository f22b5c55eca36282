"""A subject frame shaded for the wall, and the promise of one.

The live loop submits a frame and collects it later (:meth:`Shading.result`), so that the
device can shade one frame while the host reads and submits the next
(:mod:`station.subject.device_shading`); the host path's frames are done when submitted
(:class:`ShadedNow`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from station.core.products import NormalMap

__all__ = ["ShadedFrame", "ShadedNow", "Shading"]


@dataclass(frozen=True)
class ShadedFrame:
    """One relit frame as the wall takes it: 8-bit sRGB (H, W, 3), the pixels relit (H, W)
    bool, and the linear radiance (H, W, 3) float32 where it was asked for (None otherwise)."""

    srgb8: np.ndarray
    mask: np.ndarray
    linear_rgb: np.ndarray | None
    exposure: float
    """The tone map's exposure it was shown at."""


class Shading(Protocol):
    """A submitted frame."""

    exposure: float
    """The tone map's exposure it is shown at (known once submitted)."""

    def result(self) -> ShadedFrame:
        """The frame, once done; :class:`~station.core.errors.StationError` when its shading
        failed (NaN or inf), so that it never reaches a wall."""
        ...

    def normal_map(self) -> NormalMap:
        """Its normals, for the contact sheet (valid after :meth:`result`, until the next
        frame is submitted)."""
        ...

    def until_overlap(self) -> None:
        """Until the moment to read and submit the next frame: late enough that the next frame
        does not wait long behind this one (its latency), early enough that the device does
        not go idle between them (the throughput)."""
        ...


class ShadedNow:
    """A frame shaded on the host, done when it was submitted."""

    def __init__(self, frame: ShadedFrame, normals: NormalMap) -> None:
        self._frame, self._normals = frame, normals
        self.exposure = frame.exposure

    def result(self) -> ShadedFrame:
        return self._frame

    def normal_map(self) -> NormalMap:
        return self._normals

    def until_overlap(self) -> None:
        """Done already: the next frame can come at once."""
