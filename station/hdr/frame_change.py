"""Whether the probe changed since the last lighting, from single raw frames: cheap enough to
run on every frame, so a still scene costs no lighting work and a changed one costs it at once.

Each frame is linearised (green, through the calibrated inverse response) and averaged over
blocks of :data:`BLOCK`² pixels. A block counts where either frame holds it in the middle of
the code range, and is clipped to that range in both: a lamp switched on goes from black to
measured in a short exposure, from measured to saturated in a long one. The change is the
relative L1 difference of those block means against the frame of the same exposure that the
last lighting used: on the fake 10-bit camera a still scene reads under 0.3%, a lamp
switched on several per cent. The frame-to-frame noise of a block mean of 256 pixels is far
below any threshold a site would choose, so the comparison needs no noise model; a slow
drift adds up against the reference until it counts.
"""

from __future__ import annotations

import cv2
import numpy as np

from station.core.calibration import InverseResponse, saturation_code
from station.core.frames import Frame

__all__ = ["BLOCK", "FrameChange"]

BLOCK = 16
"""Pixels per block side."""
MID_RANGE = (0.05, 0.9)
"""Block means, as fractions of the saturation code's exposure, that count as measured."""


class FrameChange:
    """Block means per exposure: :meth:`observe` a frame for its change against the reference
    frame of its exposure; :meth:`mark` makes the latest frames the reference."""

    def __init__(self, response: InverseResponse) -> None:
        self._green = response.table[:, 1].astype(np.float32)
        top = float(self._green[saturation_code(response.bit_depth)])
        self._range = (MID_RANGE[0] * top, MID_RANGE[1] * top)
        self._latest: dict[float, np.ndarray] = {}
        self._reference: dict[float, np.ndarray] = {}

    @staticmethod
    def _key(frame: Frame) -> float:
        return round(frame.exposure_s * frame.gain, 12)

    def _blocks(self, frame: Frame) -> np.ndarray:
        linear = self._green[frame.pixels[..., 1]]
        height, width = linear.shape
        size = (max(width // BLOCK, 1), max(height // BLOCK, 1))
        return cv2.resize(linear, size, interpolation=cv2.INTER_AREA) / (frame.exposure_s * frame.gain)

    def observe(self, frame: Frame) -> float | None:
        """The frame's relative change against its exposure's reference; None with no reference yet."""
        blocks = self._blocks(frame)
        key = self._key(frame)
        self._latest[key] = blocks
        reference = self._reference.get(key)
        if reference is None or reference.shape != blocks.shape:
            return None
        scale = frame.exposure_s * frame.gain
        low, high = self._range[0] / scale, self._range[1] / scale
        in_range = ((blocks >= low) & (blocks <= high)) | ((reference >= low) & (reference <= high))
        new, old = (np.clip(values[in_range], low, high) for values in (blocks, reference))
        total = float(old.sum())
        return float(np.abs(new - old).sum() / total) if total > 0 else None

    def mark(self) -> None:
        """The latest frame of each exposure becomes its reference (call when a lighting is made)."""
        self._reference = dict(self._latest)
