"""``replay://DIR``: a recorded fixture played back as a camera or a subject source.

``?stream=NAME`` picks a stream when the fixture holds several of a kind. ``?pace=1``
plays at the recorded pace (sleeping to match the recorded timestamps); the default
plays as fast as the reader asks. A recorded gap longer than :data:`MAX_GAP_S` plays as
:data:`MAX_GAP_S`, with one warning, so a stalled recording (or a timestamp of ``1e12``)
never sleeps for ever; timestamps that are not finite, negative or going back in time are
refused when the fixture opens. ``?loop=1`` starts again at the end instead of ending the
stream. ``?max_brackets=N`` raises the limit on a stream's brackets or frames
(:data:`~.fixture_manifest.MAX_BRACKETS`). Frames come back with their recorded metadata,
unchanged, and are read one bracket or frame at a time.
"""

from __future__ import annotations

import logging
import math
import time

from station.core.calibration import Calibration
from station.core.errors import EndOfStream, StationError
from station.core.frames import Bracket, Frame, Intrinsics, SubjectFrame
from station.drivers.camera import Camera, DepthSource
from station.drivers.fixture import MAX_BRACKETS, Fixture

__all__ = ["MAX_GAP_S", "ReplayCamera", "ReplaySubject"]

log = logging.getLogger(__name__)

MAX_GAP_S = 2.0
"""The longest a paced replay waits between two records; a longer recorded gap plays as this."""


class _Cursor:
    """Position in a stream, with optional looping and recorded-pace sleeping."""

    def __init__(self, label: str, timestamps: list[float], *, pace: bool, loop: bool) -> None:
        self.count = len(timestamps)
        self.pace = pace
        self.loop = loop
        self.index = 0
        self._start_wall: float | None = None
        self.offsets_s = [0.0] * self.count
        """When each record is due after the first, every gap capped at MAX_GAP_S."""
        longest = 0.0
        for k in range(1, self.count):
            gap = timestamps[k] - timestamps[k - 1]
            longest = max(longest, gap)
            self.offsets_s[k] = self.offsets_s[k - 1] + min(gap, MAX_GAP_S)
        if pace and longest > MAX_GAP_S:
            log.warning(
                "%s has a recorded gap of %.3g s; a paced replay waits at most %g s between frames",
                label,
                longest,
                MAX_GAP_S,
            )

    def next_index(self) -> int:
        if self.index >= self.count:
            if not self.loop or not self.count:
                raise EndOfStream
            self.index = 0
            self._start_wall = None
        k = self.index
        if self.pace:
            now = time.monotonic()
            if self._start_wall is None or k == 0:
                self._start_wall = now
            due = self._start_wall + self.offsets_s[k]
            if due > now:
                time.sleep(due - now)
        self.index += 1
        return k


class ReplayCamera(Camera):
    """A camera stream of a fixture; each capture returns the next recorded bracket."""

    def __init__(
        self,
        folder: str,
        *,
        stream: str | None = None,
        pace: bool = False,
        loop: bool = False,
        max_brackets: int = MAX_BRACKETS,
    ) -> None:
        self.fixture = Fixture(folder, max_brackets=max_brackets)
        self.stream = self.fixture.pick_stream("camera", stream)
        info = self.fixture.streams[self.stream]
        self.source_id = f"replay:{self.stream}"
        self.exposure_latency = 0
        self._cursor = _Cursor(self.source_id, self.fixture.timestamps(self.stream), pace=pace, loop=loop)
        self._pending: list[Frame] = []
        self._recorded = sorted({float(f["exposure_s"]) for b in info["brackets"] for f in b})

    def factory_calibration(self) -> Calibration | None:
        """The fixture's checked ``calib.json``, when the recording kept one."""
        return self.fixture.calibration()

    def nominal_intrinsics(self) -> Intrinsics | None:
        calibration = self.factory_calibration()
        return None if calibration is None else calibration.intrinsics

    def default_exposures(self) -> tuple[float, ...]:
        k = self._cursor.index % max(self._cursor.count, 1)
        return tuple(sorted(float(f["exposure_s"]) for f in self.fixture.streams[self.stream]["brackets"][k]))

    def set_exposure(self, seconds: float) -> float:
        if not any(math.isclose(seconds, t, rel_tol=1e-9) for t in self._recorded):
            raise StationError(
                f"{self.source_id} holds no frame at {seconds:.6g} s (it has {self._recorded})"
            )
        return seconds

    def capture_bracket(self, exposures_s=None) -> Bracket:
        """The next recorded bracket; ``exposures_s``, when given, must be the recorded ones."""
        bracket = self.fixture.bracket(self.stream, self._cursor.next_index())
        if exposures_s is not None:
            wanted = sorted(float(t) for t in exposures_s)
            if len(wanted) != len(bracket.exposures_s) or not all(
                math.isclose(a, b, rel_tol=1e-9) for a, b in zip(wanted, bracket.exposures_s, strict=True)
            ):
                raise StationError(
                    f"{self.source_id} recorded exposures {list(bracket.exposures_s)}, not {wanted}"
                )
        return bracket

    def grab(self) -> Frame:
        """Frames one by one, in recorded order."""
        if not self._pending:
            self._pending = list(self.capture_bracket().frames)
        return self._pending.pop(0)


class ReplaySubject(DepthSource):
    """A subject stream of a fixture. A looping replay keeps the frames it has decoded (up to
    ``CACHED_FRAMES``), so playing a short recording over and over costs no decoding."""

    CACHED_FRAMES = 64

    def __init__(
        self,
        folder: str,
        *,
        stream: str | None = None,
        pace: bool = False,
        loop: bool = False,
        max_brackets: int = MAX_BRACKETS,
    ) -> None:
        self.fixture = Fixture(folder, max_brackets=max_brackets)
        self.stream = self.fixture.pick_stream("subject", stream)
        self.source_id = f"replay:{self.stream}"
        self.paced = pace
        self._cursor = _Cursor(self.source_id, self.fixture.timestamps(self.stream), pace=pace, loop=loop)
        self._decoded: dict[int, SubjectFrame] | None = (
            {} if loop and self._cursor.count <= self.CACHED_FRAMES else None
        )

    def read(self) -> SubjectFrame:
        index = self._cursor.next_index()
        if self._decoded is None:
            return self.fixture.subject_frame(self.stream, index)
        if index not in self._decoded:
            frame = self.fixture.subject_frame(self.stream, index)
            for array in (frame.depth_m, frame.texture_rgb, frame.mask):
                array.setflags(write=False)  # shared by every later read of this frame
            self._decoded[index] = frame
        return self._decoded[index]
