"""Brackets from a camera that changes exposure every frame: a sliding window over a cycle.

A burst (:meth:`~station.drivers.camera.Camera.capture_bracket`) waits out the camera's
exposure latency after every change, so a 4-exposure bracket on a camera one frame late
costs 8 frames (267 ms at 30 fps) and comes once per burst. A camera whose exposure
pipeline queues one setting per frame (:attr:`~station.drivers.camera.Camera.cycles_exposures`)
can instead be asked for the next exposure of the cycle before every grab: each frame then
carries one of the bracket's exposures, and after every frame the newest frame of each
exposure makes a bracket. A change in the scene reaches a bracket one frame after it
happens, not one burst; the merge's consistency test (deghosting) keeps the older frames of
a window from averaging in what has changed since.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from station.core.errors import StationError
from station.core.frames import Bracket, Frame, check_exposures
from station.drivers.camera import EXPOSURE_MATCH_REL, Camera

__all__ = ["ExposureCycle"]


class ExposureCycle:
    """The exposures of one bracket asked for in turn, one per frame, and the newest frame of
    each kept: :meth:`step` grabs and keeps one frame, :meth:`bracket` gives the window once every
    exposure has a frame. Frames whose exposure is none of the bracket's (a request not yet
    applied, say) are dropped and counted in :attr:`dropped`."""

    def __init__(self, camera: Camera, exposures_s: Sequence[float] | None = None) -> None:
        self.camera = camera
        wanted = check_exposures(camera.default_exposures() if exposures_s is None else exposures_s)
        self.requested: tuple[float, ...] = tuple(sorted(wanted))
        self.applied: list[float] = []
        self._slots: list[Frame | None] = [None] * len(self.requested)
        self._next = 0
        self.frames = 0
        """Frames grabbed."""
        self.dropped = 0
        """Frames that carried no exposure of the bracket."""

    def retarget(self, exposures_s: Sequence[float]) -> None:
        """Cycle through other exposures from the next frame on (the old frames are forgotten)."""
        self.requested = tuple(sorted(check_exposures(exposures_s)))
        self.applied = []
        self._slots = [None] * len(self.requested)
        self._next = 0

    def step(self) -> Frame:
        """Grab the next frame of the cycle and keep it."""
        frame = self.grab()
        self.keep(frame)
        return frame

    def grab(self) -> Frame:
        """Ask for the next exposure of the cycle and grab one frame (not kept yet: a thread
        that shares the window keeps it under its lock, :meth:`keep`)."""
        index = self._next % len(self.requested)
        applied = self.camera.set_exposure(self.requested[index])
        others = self.applied[:index] + self.applied[index + 1 :]
        if any(math.isclose(applied, other, rel_tol=EXPOSURE_MATCH_REL) for other in others):
            raise StationError(
                f"{self.camera.source_id} applies {self.requested[index]:.6g} s as {applied:.6g} s, "
                "which another exposure of the bracket already gives; choose exposures further apart"
            )
        if len(self.applied) < len(self.requested):
            self.applied.append(applied)
        else:
            self.applied[index] = applied
        self._next += 1
        return self.camera.grab()

    def keep(self, frame: Frame) -> None:
        """Put a frame in the slot of its exposure (or count it dropped)."""
        self.frames += 1
        slot = self._slot_of(frame)
        if slot is None:
            self.dropped += 1
        else:
            self._slots[slot] = frame

    def _slot_of(self, frame: Frame) -> int | None:
        for index, applied in enumerate(self.applied):
            if math.isclose(frame.exposure_s, applied, rel_tol=EXPOSURE_MATCH_REL):
                return index
        return None

    def bracket(self) -> Bracket | None:
        """The newest frame of every exposure, None until each has one."""
        if any(frame is None for frame in self._slots):
            return None
        return Bracket.of([frame for frame in self._slots if frame is not None])
