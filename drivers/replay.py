"""``replay://DIR``: a recorded fixture played back as a camera, a subject or a lighting source.

``?stream=NAME`` picks a stream when the fixture holds several of a kind. ``?pace=1``
plays at the recorded pace (sleeping to match the recorded timestamps); the default
plays as fast as the reader asks. A recorded gap longer than :data:`MAX_GAP_S` plays as
:data:`MAX_GAP_S`, with one warning, so a stalled recording (or a timestamp of ``1e12``)
never sleeps for ever; timestamps that are not finite, negative or going back in time are
refused when the fixture opens. ``?loop=1`` starts again at the end instead of ending the
stream; paced, the first record comes again the mean recorded gap after the last (or
:data:`MAX_GAP_S` when the recording spans no time), so a loop keeps the recording's cadence
instead of replaying as fast as it is read. ``?max_brackets=N`` raises the limit on a stream's
brackets, frames or messages (:data:`~.fixture_manifest.MAX_BRACKETS`). Frames come back
with their recorded metadata, unchanged, and are read one bracket or frame at a time.

A lighting stream (:class:`ReplayLighting`, Site B's ``--lighting replay://DIR``) plays at the
recorded pace by default: Site B shows each lighting when Site A sent it, and one played as fast
as it is read would only show the last. Its messages come back byte for byte as received,
except that each new pass of a looping replay gives every header a session of its own
(``SESSION-passN``), so Site B takes the pass as a restarted Site A rather than refusing its
sequence numbers as old.
"""

from __future__ import annotations

import json
import logging
import math
import time
from typing import Any

from station.core.calibration import Calibration
from station.core.errors import EndOfStream, StationError
from station.core.frames import Bracket, Frame, Intrinsics, SubjectFrame
from station.core.lighting_decode import read_header
from station.core.lighting_message import MessageError
from station.drivers.camera import Camera, DepthSource
from station.drivers.fixture import MAX_BRACKETS, Fixture

__all__ = ["MAX_BATCH", "MAX_GAP_S", "PlaybackCursor", "ReplayCamera", "ReplayLighting", "ReplaySubject"]

log = logging.getLogger(__name__)

MAX_GAP_S = 2.0
"""The longest a paced replay waits between two records; a longer recorded gap plays as this."""
MAX_BATCH = 64
"""The most messages one receive of a paced lighting replay returns (as Site B's subscriber)."""


class PlaybackCursor:
    """Position in a stream, with optional looping and recorded-pace sleeping; ``passes``
    counts how many times a looping replay has started again from the first record."""

    def __init__(
        self, label: str, timestamps: list[float], *, pace: bool, loop: bool, loop_gap_s: float | None = None
    ) -> None:
        self.count = len(timestamps)
        self.pace = pace
        self.loop = loop
        self.index = 0
        self.passes = 0
        self._start_wall: float | None = None
        """When the first record of this pass was due (paced only)."""
        self.offsets_s = [0.0] * self.count
        """When each record is due after the first, every gap capped at MAX_GAP_S."""
        longest = 0.0
        for k in range(1, self.count):
            gap = timestamps[k] - timestamps[k - 1]
            longest = max(longest, gap)
            self.offsets_s[k] = self.offsets_s[k - 1] + min(gap, MAX_GAP_S)
        span = self.offsets_s[-1] if self.count else 0.0
        self.loop_gap_s = loop_gap_s or (span / (self.count - 1) if span > 0 else MAX_GAP_S)
        """How long after a pass's last record a paced loop plays the first again (the mean
        recorded gap unless the caller knows the source's own rate)."""
        if pace and longest > MAX_GAP_S:
            log.warning(
                "%s has a recorded gap of %.3g s; a paced replay waits at most %g s between frames",
                label,
                longest,
                MAX_GAP_S,
            )

    def next_index(self) -> int:
        """The next record's index, once it is due."""
        wait = self.wait_s()
        if wait > 0:
            time.sleep(wait)
        return self.advance()

    def wait_s(self) -> float:
        """Seconds until the next record is due (0 unpaced); :class:`EndOfStream` at the end."""
        if self.index >= self.count:
            if not self.loop or not self.count:
                raise EndOfStream
            self.index = 0
            self.passes += 1
            if self._start_wall is not None:
                self._start_wall += self.offsets_s[-1] + self.loop_gap_s
        if not self.pace:
            return 0.0
        now = time.monotonic()
        if self._start_wall is None or (self.index == 0 and self._start_wall < now):
            self._start_wall = now  # a pass the reader comes late to starts then, with no burst
        return max(0.0, self._start_wall + self.offsets_s[self.index] - now)

    def advance(self) -> int:
        """The index of the record :meth:`wait_s` was asked about, taken."""
        self.index += 1
        return self.index - 1


class ReplayCamera(Camera):
    """A camera stream of a fixture; each capture returns the next recorded bracket. A looping
    replay keeps the brackets it has decoded (up to ``CACHED_BRACKETS``), as a looping subject
    keeps its frames: decoding the fixture's PNGs again every second was 20 ms of a core that
    the shading's kernels wanted."""

    CACHED_BRACKETS = 16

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
        self._cursor = PlaybackCursor(
            self.source_id, self.fixture.timestamps(self.stream), pace=pace, loop=loop
        )
        self._pending: list[Frame] = []
        self._recorded = sorted({float(f["exposure_s"]) for b in info["brackets"] for f in b})
        self._decoded: dict[int, Bracket] | None = (
            {} if loop and self._cursor.count <= self.CACHED_BRACKETS else None
        )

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
        bracket = self._bracket(self._cursor.next_index())
        if exposures_s is not None:
            wanted = sorted(float(t) for t in exposures_s)
            if len(wanted) != len(bracket.exposures_s) or not all(
                math.isclose(a, b, rel_tol=1e-9) for a, b in zip(wanted, bracket.exposures_s, strict=True)
            ):
                raise StationError(
                    f"{self.source_id} recorded exposures {list(bracket.exposures_s)}, not {wanted}"
                )
        return bracket

    def _bracket(self, index: int) -> Bracket:
        if self._decoded is None:
            return self.fixture.bracket(self.stream, index)
        if index not in self._decoded:
            bracket = self.fixture.bracket(self.stream, index)
            for frame in bracket.frames:
                frame.pixels.setflags(write=False)  # shared by every later capture of this bracket
            self._decoded[index] = bracket
        return self._decoded[index]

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
        self._cursor = PlaybackCursor(
            self.source_id, self.fixture.timestamps(self.stream), pace=pace, loop=loop
        )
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


class ReplayLighting:
    """A lighting stream of a fixture, as Site B's message source
    (:class:`~station.loop.sites.remote_worker.MessageSource`); paced by default."""

    def __init__(
        self,
        folder: str,
        *,
        stream: str | None = None,
        loop: bool = False,
        pace: bool = True,
        max_brackets: int = MAX_BRACKETS,
    ) -> None:
        self.fixture = Fixture(folder, max_brackets=max_brackets)
        self.stream = self.fixture.pick_stream("lighting", stream)
        self.source_id = f"replay://{folder}?stream={self.stream}"
        self._cursor = PlaybackCursor(
            self.source_id, self.fixture.timestamps(self.stream), pace=pace, loop=loop
        )
        self._playing = True

    @property
    def connected(self) -> bool:
        """True until the recording has ended or the replay was closed."""
        return self._playing

    def receive(self, timeout_s: float) -> list[list[bytes]]:
        """The messages due by now, oldest first, waiting up to ``timeout_s`` for the first (an
        empty list when none is due by then); unpaced, the next message alone. Each message is
        its frames; :class:`EndOfStream` once a replay that does not loop has given them all."""
        try:
            wait = self._cursor.wait_s()
        except EndOfStream:
            self._playing = False
            raise
        if wait > 0:
            time.sleep(min(wait, timeout_s))
            if wait > timeout_s:
                return []
        messages = [self._message()]
        while self._cursor.pace and len(messages) < MAX_BATCH and self._due():
            messages.append(self._message())
        return messages

    def report(self) -> dict[str, Any]:
        """The messages recorded and the pass playing now (0 for the first)."""
        return {"recorded": self._cursor.count, "pass": self._cursor.passes}

    def request_snapshot(self) -> None:
        """Nothing to ask: a recording plays what it holds (a confirm of a lighting it lacks
        is skipped by Site B)."""

    def close(self) -> None:
        self._playing = False

    def __enter__(self) -> ReplayLighting:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _due(self) -> bool:
        """Whether the next message is due now (not at the end: the next receive says so)."""
        try:
            return self._cursor.wait_s() == 0
        except EndOfStream:
            return False

    def _message(self) -> list[bytes]:
        """The message the cursor points at, taken, with its session renamed after the first pass."""
        passes = self._cursor.passes
        frames = self.fixture.lighting_message(self.stream, self._cursor.advance())
        if passes:
            frames[0] = _renamed_session(frames[0], f"-pass{passes}")
        return frames


def _renamed_session(header: bytes, suffix: str) -> bytes:
    """A lighting header whose session ends in ``suffix``; a frame that is not a readable header
    stays as it was, for Site B to refuse as it would have."""
    try:
        fields = read_header(header)
    except MessageError:
        return header
    if not isinstance(fields.get("session"), str):
        return header
    return json.dumps({**fields, "session": fields["session"] + suffix}).encode()
