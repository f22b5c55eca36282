"""Site B's half of the live loop: subject frames → normals → relight → tone map → walls, each
with the newest good lighting.

A paced source (frames on its own clock: a device, a paced replay) is read by a reader
thread into a bounded drop-oldest queue; a source that delivers only when asked (a replay
played as fast as possible, the fake) is read by the shading thread itself, since a frame
read ahead would only wait in a queue (60 ms p50 latency at 62 fps, against 16 ms read on
demand). A frame whose shading fails (NaN, no depth) is skipped with a warning, so NaN never
reaches a wall. The tone map's exposure is fixed from the first frame, so brightness changes
on the wall are the lighting's, not the tone mapper's.

On the device path (:meth:`Pipeline.submit`) one frame is in flight: the next frame is read
and submitted before the last one is collected and handed to the walls, so the host's work
overlaps the device's. It is read once the last frame is nearly done
(:meth:`~station.subject.shaded.Shading.until_overlap`), not at once: read at once it waited
behind the whole of the last frame, and the latency was two frames' time. Each frame's host
work (the thread's own CPU time: reading, submitting, handing over, not waiting) is the
``shading host`` stage.

The first relit frame ends start-up (:attr:`ShadingWorker.warm_at`): its normals and relight
build their OpenCL programs. ``seconds`` in the settings counts from there.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from station.core.errors import CameraDisconnected, EndOfStream, StationError
from station.core.frames import SubjectFrame
from station.core.products import Lighting
from station.drivers.camera import DepthSource
from station.loop.pipeline import Pipeline
from station.loop.queues import Closed, DropOldestQueue
from station.loop.reconnect import reopen_with_backoff
from station.loop.results import LastFrame, RunResult
from station.loop.settings import RunSettings
from station.loop.telemetry import Telemetry
from station.loop.wall_worker import WallWorker
from station.subject.shaded import Shading
from station.walls import WallFrame

__all__ = ["ShadingWorker"]


class ShadingWorker:
    """Shades subject frames in the calling thread (:meth:`run`) until the subject ends, the
    settings' frame count is reached or ``stop`` is set."""

    def __init__(
        self,
        subject: DepthSource,
        pipeline: Pipeline,
        settings: RunSettings,
        telemetry: Telemetry,
        result: RunResult,
        stop: threading.Event,
        walls: Sequence[WallWorker],
    ) -> None:
        self.subject, self.pipeline, self.settings = subject, pipeline, settings
        self.telemetry, self.result, self.stop, self.walls = telemetry, result, stop, walls
        self.queue: DropOldestQueue[tuple[SubjectFrame, float]] = DropOldestQueue(settings.subject_queue)
        self.warm_at: float | None = None
        """``time.perf_counter()`` when the first frame was relit (the end of start-up)."""
        self.ended_at: float | None = None
        """... and when the last one was."""
        self.warm_cpu_s = self.ended_cpu_s = 0.0
        """``time.process_time()`` at the same two moments (all threads' CPU: the cores used)."""
        self._shown_lighting: Lighting | None = None
        self._in_flight: _Submitted | None = None
        self._linear = any(wall.wall.wants_linear for wall in walls)
        self.last: _Submitted | None = None
        """The last frame handed to the walls, whose normals stay readable (:meth:`last_frame`)."""

    def read_ahead(self) -> None:
        """The reader thread's body, for a paced source."""
        while not self.stop.is_set():
            try:
                item = self._read()
            except EndOfStream:
                break
            self.queue.put(item)
        self.queue.close()

    def run(
        self,
        lighting: Callable[[], Lighting],
        tick: Callable[[float], None],
        warm: Callable[[float], None],
    ) -> None:
        """Shade with the newest ``lighting()``; ``warm(now)`` once the first frame is relit,
        ``tick(now)`` when the telemetry is due."""
        while not (self.stop.is_set() or self._enough()):
            if self._in_flight is not None:
                self._in_flight.shading.until_overlap()
            cpu = time.thread_time()
            try:
                item = self._next()
            except Closed:
                break
            submitted = None if item is None else self._submit(*item, lighting())
            self._collect(warm)  # the frame before, while the device shades this one
            self._in_flight = submitted
            if submitted is not None:
                self.pipeline.times.add("shading host", (time.thread_time() - cpu) * 1e3)
            now = time.perf_counter()
            if self.telemetry.due(now):
                tick(now)
        self._collect(warm)

    def last_frame(self) -> LastFrame | None:
        """The final frame's lighting, normals and 8-bit image, for the contact sheet."""
        last = self.last
        if last is None:
            return None
        return LastFrame(last.lighting, last.shading.normal_map(), last.shading.result().srgb8)

    def _enough(self) -> bool:
        """Whether the settings' frame count or warm seconds are reached."""
        frames, seconds = self.settings.frames, self.settings.seconds
        if frames is not None and self.result.frames + (self._in_flight is not None) >= frames:
            return True
        warm_at = self.warm_at
        return seconds is not None and warm_at is not None and time.perf_counter() - warm_at >= seconds

    def _read(self) -> tuple[SubjectFrame, float]:
        """The subject's next frame; a depth camera that is lost is reopened with backoff while
        the wall keeps its last frame (:class:`EndOfStream` if the loop stops meanwhile)."""
        while True:
            try:
                frame = self.pipeline.times.run("subject", self.subject.read)
                return frame, time.perf_counter()
            except CameraDisconnected as error:
                name, consequence = self.subject.source_id, "the wall keeps its last frame"
                back = reopen_with_backoff(
                    name, self.subject.reopen, error, self.settings, self.telemetry, self.stop, consequence
                )
                if not back:
                    raise EndOfStream from None
                self.result.subject_reconnects += 1

    def _next(self) -> tuple[SubjectFrame, float] | None:
        """The next frame to shade: the newest waiting one of a paced source (None when none
        came in a quarter second), or one read now; :class:`Closed` when the subject ended."""
        if not self.subject.paced:
            try:
                return self._read()
            except EndOfStream:
                raise Closed from None
        return self.queue.get(timeout_s=0.25)

    def _submit(self, frame: SubjectFrame, captured_s: float, lighting: Lighting) -> _Submitted | None:
        """Start shading one frame (None when it was skipped)."""
        try:
            shading = self.pipeline.submit(frame, lighting, self.result.exposure, self._linear)
        except StationError as error:
            self._skip(frame, error)
            return None
        self.result.exposure = shading.exposure
        return _Submitted(frame, captured_s, lighting, shading)

    def _collect(self, warm: Callable[[float], None]) -> None:
        """Hand the frame in flight to the walls, once done (skipped when its shading failed)."""
        submitted, self._in_flight = self._in_flight, None
        if submitted is None:
            return
        try:
            shaded = submitted.shading.result()
        except StationError as error:
            self._skip(submitted.frame, error)
            return
        frame = submitted.frame
        shown = WallFrame(
            self.result.frames,
            shaded.linear_rgb,
            shaded.srgb8,
            shaded.mask,
            frame.sequence,
            submitted.captured_s,
        )
        for wall in self.walls:
            wall.put(shown)
        self.result.frames += 1
        self.last = submitted
        self._first_use(submitted.lighting)
        self.ended_at = done = time.perf_counter()
        self.ended_cpu_s = time.process_time()
        if self.warm_at is None:
            self.warm_at, self.warm_cpu_s = done, self.ended_cpu_s
            warm(done)

    def _skip(self, frame: SubjectFrame, error: StationError) -> None:
        self.result.frames_skipped += 1
        self.telemetry.warn(f"skipped subject frame {frame.sequence}: {error}")

    def _first_use(self, lighting: Lighting) -> None:
        """The first frame shaded with a new lighting: how long after its capture it was done."""
        if lighting is self._shown_lighting:
            return
        self._shown_lighting = lighting
        if self.warm_at is None:  # the lighting the run starts with: its first frame is start-up
            return
        latencies = self.result.lighting_latencies_ms
        if not lighting.reused and lighting.captured_s is not None and len(latencies) < 100_000:
            latencies.append((time.time() - lighting.captured_s) * 1e3)


@dataclass
class _Submitted:
    """A subject frame whose shading was started, with what it was shaded with."""

    frame: SubjectFrame
    captured_s: float
    lighting: Lighting
    shading: Shading
