"""The interfaces every source implements: :class:`Camera` for brackets, :class:`DepthSource` for the subject.

A camera applies an exposure a few frames late (``exposure_latency``: frames after a
change that still carry the old exposure). :meth:`Camera.capture_bracket` owns the
logic that hides this: it drops the frames in flight and checks each frame it keeps
against the exposure that was applied, so a bracket never holds a stale frame.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Self

from station.core.calibration import Calibration
from station.core.errors import CameraDisconnected, StaleFrameError, StationError
from station.core.frames import Bracket, Frame, Intrinsics, SubjectFrame, check_exposures

__all__ = ["Camera", "DepthSource", "DeviceCamera"]

EXPOSURE_MATCH_REL = 1e-3
"""How close a frame's exposure must be to the applied one to count as taken with it."""


class Camera(ABC):
    """A camera that can change exposure and deliver frames; use it as a context manager."""

    source_id: str = "camera"
    live: bool = False
    """True for a device that captures now (a step test and repeated brackets make sense)."""
    exposure_latency: int = 0
    cycles_exposures: bool = False
    """True for a camera whose exposure pipeline queues one setting per frame, so each frame can
    take the next exposure of a bracket (:class:`~station.drivers.exposure_cycle.ExposureCycle`)
    instead of waiting out the latency after every change."""
    max_stale_frames: int = 8
    """Frames past the advertised latency that may still be stale before giving up."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:  # noqa: B027 - most cameras hold nothing to release
        """Release the device."""

    def reopen(self) -> None:  # noqa: B027 - sources without a device have nothing to reconnect
        """Connect again after :class:`~station.core.errors.CameraDisconnected`; raises it again
        while the device is still gone (the live loop retries with backoff)."""

    def factory_calibration(self) -> Calibration | None:
        """A calibration the source itself knows (a fake's truth, a fixture's calib.json), if any."""
        return None

    def nominal_intrinsics(self) -> Intrinsics | None:
        """The lens's pinhole model from its data sheet or a recording, if the source knows it."""
        return None

    @abstractmethod
    def set_exposure(self, seconds: float) -> float:
        """Ask for an exposure; return the exposure the camera actually applies."""

    @abstractmethod
    def grab(self) -> Frame:
        """The next frame, with the settings it was really taken with."""

    @abstractmethod
    def default_exposures(self) -> tuple[float, ...]:
        """A bracket that suits this camera's scene, shortest first."""

    def capture_bracket(self, exposures_s: Sequence[float] | None = None) -> Bracket:
        """One frame per exposure, each verified to carry the exposure that was applied."""
        wanted = check_exposures(self.default_exposures() if exposures_s is None else exposures_s)
        frames = []
        for seconds in sorted(wanted):
            applied = self.set_exposure(seconds)
            for _ in range(self.exposure_latency):
                self.grab()
            frames.append(self._first_frame_with(applied))
        return Bracket.of(frames)

    def _first_frame_with(self, applied_s: float) -> Frame:
        for _ in range(self.max_stale_frames + 1):
            frame = self.grab()
            if math.isclose(frame.exposure_s, applied_s, rel_tol=EXPOSURE_MATCH_REL):
                return frame
        raise StaleFrameError(
            f"{self.source_id} still delivered frames at {frame.exposure_s:.6g} s "
            f"{self.exposure_latency + self.max_stale_frames + 1} frames after switching to {applied_s:.6g} s"
        )


class DeviceCamera(Camera):
    """A camera on a device that is opened, closed and opened again (V4L2, PTP): ``reopen``
    closes it and runs ``_open``, and a device still gone is a CameraDisconnected."""

    @abstractmethod
    def _open(self) -> None:
        """Open the device and apply the settings this camera holds (exposure, format)."""

    def reopen(self) -> None:
        self.close()
        try:
            self._open()
        except StationError as error:
            raise CameraDisconnected(str(error)) from None


class DepthSource(ABC):
    """A source of :class:`SubjectFrame`; use it as a context manager."""

    source_id: str = "subject"
    paced: bool = False
    """True when frames arrive on the source's own clock (a device, a paced replay): the live
    loop then drops the oldest waiting frame rather than making the source wait."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:  # noqa: B027 - most sources hold nothing to release
        """Release the device."""

    def reopen(self) -> None:  # noqa: B027 - sources without a device have nothing to reconnect
        """Connect again after :class:`~station.core.errors.CameraDisconnected` (an RGB-D camera
        unplugged); raises it again while the device is still gone (the loop retries with backoff)."""

    @abstractmethod
    def read(self) -> SubjectFrame:
        """The next subject frame; raises :class:`~station.core.errors.EndOfStream` when a finite
        source ends."""
