"""The live capture-and-relight loop: lighting and subject in threads of their own.

    camera ─▶ lighting thread: bracket → check → merge → unwrap → lights (+ specular map)
                                                              │ publishes the latest good lighting
    subject ─▶ reader thread ─▶ [queue] ─▶ shading (calling thread): normals → relight → tone map
               (paced sources only; others are read by the shading thread when it is ready)
                                                              │
                                              [queue] ─▶ one thread per wall: show

Subject frames are always relit with the latest good lighting, so a slow or failing
bracket never stalls the wall. Queues are bounded and drop their oldest frame (counted as
dropped), so a consumer that falls behind sees the newest frame and latency stays bounded.
A source that delivers only when asked (a replay played as fast as possible, the fake) is
read by the shading thread itself: a frame read ahead would only wait in a queue, which
measured 60 ms p50 latency at 62 fps against 16 ms read on demand.

Faults: a camera that raises :class:`~station.core.errors.CameraDisconnected` is reopened with
exponential backoff while relighting goes on, logged once per incident; a bracket that
fails :func:`station.hdr.bracket_check.bracket_problem` is discarded with a warning; a subject
frame whose shading fails (NaN, no depth) is skipped with a warning, so NaN never reaches
a wall. :meth:`LiveLoop.stop` (SIGTERM in the CLI) or Ctrl-C ends the run cleanly: every
wall shows what it was given, then closes (the video is finalised, the last PNG whole).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from station.core.errors import CameraDisconnected, EndOfStream, StationError
from station.core.frames import SubjectFrame
from station.drivers.camera import Camera, DepthSource
from station.hdr.bracket_check import bracket_problem
from station.loop.pipeline import Lighting, Pipeline, StageTimes
from station.loop.queues import Closed, DropOldestQueue
from station.loop.telemetry import Telemetry
from station.subject.normals import NormalMap
from station.subject.relight import RelitFrame
from station.subject.tonemap import auto_exposure, tonemap_srgb8
from station.walls import Wall, WallFrame

__all__ = ["LastFrame", "LiveLoop", "LoopSettings", "RunResult"]


@dataclass(frozen=True)
class LastFrame:
    """The final frame's products, kept for the demo's contact sheet."""

    lighting: Lighting
    subject: SubjectFrame
    normals: NormalMap
    relit: RelitFrame
    srgb8: np.ndarray


@dataclass(frozen=True)
class LoopSettings:
    frames: int | None = None
    """Stop after this many relit frames (None: until the subject ends or a stop)."""
    exposures_s: Sequence[float] | None = None
    lighting_interval_s: float = 1.0
    """Shortest time between brackets: a bracket costs the other core ~40 ms here."""
    subject_queue: int = 1
    """Frames of a paced source that may wait for shading (the newest wins)."""
    first_lighting_timeout_s: float = 30.0
    reconnect_first_s: float = 0.1
    reconnect_max_s: float = 2.0


@dataclass
class RunResult:
    frames: int = 0
    elapsed_s: float = 0.0
    lighting_updates: int = 0
    lighting_reused: int = 0
    """Of the updates, those whose probe had not changed enough to resample the lights."""
    brackets_discarded: int = 0
    camera_reconnects: int = 0
    frames_skipped: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    shown: dict[str, int] = field(default_factory=dict)
    latency_ms: dict[str, float | None] = field(default_factory=dict)
    stage_ms: dict[str, float] = field(default_factory=dict)
    warnings: int = 0
    exposure: float | None = None
    interrupted: bool = False
    last: LastFrame | None = None

    @property
    def fps(self) -> float:
        return self.frames / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def summary(self) -> dict:
        lights = self.last.lighting.lights if self.last else None
        return {
            "frames": self.frames,
            "fps": round(self.fps, 2),
            "elapsed_s": round(self.elapsed_s, 3),
            "latency_ms": self.latency_ms,
            "lighting_updates": self.lighting_updates,
            "lighting_reused": self.lighting_reused,
            "brackets_discarded": self.brackets_discarded,
            "camera_reconnects": self.camera_reconnects,
            "frames_skipped": self.frames_skipped,
            "dropped": self.dropped,
            "shown": self.shown,
            "stage_ms": {name: round(ms, 3) for name, ms in self.stage_ms.items()},
            "lights": lights.count if lights else 0,
            "lights_sampled": lights.sampled_count if lights else 0,
            "warnings": self.warnings,
            "tonemap_exposure": self.exposure,
            "interrupted": self.interrupted,
        }


class _WallWorker:
    """One wall behind its own queue and thread; it closes the wall when the queue is done."""

    def __init__(
        self, wall: Wall, telemetry: Telemetry, times: StageTimes, errors: list[BaseException]
    ) -> None:
        self.wall = wall
        self.times = times
        self.stage = f"show {wall.name.split(':')[0]}"
        self.queue: DropOldestQueue[WallFrame] = DropOldestQueue(wall.queue_size)
        self.telemetry = telemetry
        self.errors = errors
        self.shown = 0
        self.finished = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"wall {wall.name}", daemon=True)

    def _run(self) -> None:
        try:
            while True:
                try:
                    frame = self.queue.get(timeout_s=None)
                except Closed:
                    return
                try:
                    self.times.run(self.stage, lambda f=frame: self.wall.show(f))
                except StationError as error:
                    self.telemetry.warn(
                        f"{self.wall.name} could not show a frame: {error}", key=self.wall.name
                    )
                    continue
                self.shown += 1
                self.telemetry.resolve(self.wall.name, f"{self.wall.name} shows frames again")
                self.telemetry.frame_shown((time.perf_counter() - frame.captured_s) * 1e3)
        except BaseException as error:  # a bug: stop the loop and let the caller see it
            self.errors.append(error)
        finally:
            self.finished.set()
            try:
                self.wall.close()
            except BaseException as error:
                self.errors.append(error)


class LiveLoop:
    """The threads of one run, from :meth:`run` until the subject ends, ``frames`` or a stop."""

    def __init__(
        self,
        camera: Camera,
        subject: DepthSource,
        walls: Sequence[Wall],
        pipeline: Pipeline,
        settings: LoopSettings | None = None,
        telemetry: Telemetry | None = None,
    ) -> None:
        self.camera, self.subject, self.pipeline = camera, subject, pipeline
        self.settings = settings or LoopSettings()
        self.telemetry = telemetry or Telemetry()
        self.result = RunResult()
        self._errors: list[BaseException] = []
        self._stop = threading.Event()
        self._have_lighting = threading.Event()
        self._camera_done = threading.Event()
        self._lighting: Lighting | None = None
        self._exposures: tuple[float, ...] = ()
        self._camera_state = "ok"
        self._subject_queue: DropOldestQueue[tuple[SubjectFrame, float]] = DropOldestQueue(
            self.settings.subject_queue
        )
        self._workers = [_WallWorker(wall, self.telemetry, pipeline.times, self._errors) for wall in walls]

    def stop(self) -> None:
        """End the run soon, cleanly (safe from a signal handler or another thread)."""
        self._stop.set()

    def run(self) -> RunResult:
        threads = [
            threading.Thread(target=self._guarded(self._lighting_thread), name="lighting", daemon=True)
        ]
        if self.subject.paced:
            threads.append(
                threading.Thread(target=self._guarded(self._subject_thread), name="subject", daemon=True)
            )
        for worker in self._workers:
            worker.thread.start()
        start = time.perf_counter()
        try:
            threads[0].start()
            self._wait_for_lighting()
            for thread in threads[1:]:
                thread.start()
            self._shade_until_done()
        except KeyboardInterrupt:
            self.result.interrupted = True
        finally:
            self._stop.set()
            self._subject_queue.close()
            for thread in threads:
                if thread.ident is not None:  # started
                    thread.join(timeout=5)
            for worker in self._workers:
                worker.queue.close()
            for worker in self._workers:
                worker.thread.join(timeout=30)
            self.result.elapsed_s = time.perf_counter() - start
            self._finish()
        if self._errors:
            raise self._errors[0]
        return self.result

    def _guarded(self, body):
        def run() -> None:
            try:
                body()
            except BaseException as error:
                self._errors.append(error)
                self._stop.set()

        return run

    # The lighting thread ------------------------------------------------------------

    def _lighting_thread(self) -> None:
        previous = None
        response = self.pipeline.merge.response
        camera = self.camera
        while not self._stop.is_set():
            try:
                bracket = self.pipeline.times.run(
                    "capture", lambda: camera.capture_bracket(self.settings.exposures_s)
                )
            except EndOfStream:
                break
            except CameraDisconnected as error:
                self._reconnect(error)
                continue
            except StationError as error:  # a stale frame after an exposure change, say
                self._discard(f"a bracket from {camera.source_id} failed: {error}")
                continue
            problem = bracket_problem(bracket, previous, response)
            if problem is not None:
                self._discard(f"discarded a bracket from {camera.source_id}: {problem}")
                continue
            previous = bracket
            try:
                lighting = self.pipeline.light(bracket)
            except StationError as error:
                self._discard(f"discarded a bracket from {camera.source_id}: {error}")
                continue
            self._publish(lighting, bracket.exposures_s)
            self._stop.wait(self.settings.lighting_interval_s)
        self._camera_done.set()

    def _publish(self, lighting: Lighting, exposures: tuple[float, ...]) -> None:
        self._lighting = lighting
        self._exposures = exposures
        self.result.lighting_updates += 1
        self.result.lighting_reused += lighting.reused
        if not lighting.reused:
            for worker in self._workers:
                worker.wall.lighting(lighting)
        self._have_lighting.set()

    def _discard(self, message: str) -> None:
        self.result.brackets_discarded += 1
        self.telemetry.warn(message)
        self._stop.wait(min(self.settings.lighting_interval_s, 0.5))

    def _reconnect(self, error: CameraDisconnected) -> None:
        name = self.camera.source_id
        self._camera_state = "disconnected"
        self.telemetry.warn(
            f"{name} disconnected ({error}); relighting goes on with the last good lighting",
            key=f"camera {name}",
        )
        lost = time.perf_counter()
        delay = self.settings.reconnect_first_s
        while not self._stop.wait(delay):
            try:
                self.camera.reopen()
            except CameraDisconnected:
                delay = min(2 * delay, self.settings.reconnect_max_s)
                continue
            self.result.camera_reconnects += 1
            self._camera_state = "ok"
            self.telemetry.resolve(
                f"camera {name}", f"{name} reconnected after {time.perf_counter() - lost:.1f} s"
            )
            return

    def _wait_for_lighting(self) -> None:
        deadline = time.perf_counter() + self.settings.first_lighting_timeout_s
        while not self._have_lighting.wait(0.05):
            if self._errors:
                return
            if self._camera_done.is_set() or self._stop.is_set():
                raise StationError(
                    f"{self.camera.source_id} gave no usable bracket, so there is nothing to relight with"
                )
            if time.perf_counter() > deadline:
                raise StationError(
                    f"{self.camera.source_id} gave no usable bracket in "
                    f"{self.settings.first_lighting_timeout_s:.0f} s, so there is nothing to relight with"
                )

    # The subject reader and the shading ----------------------------------------------

    def _subject_thread(self) -> None:
        while not self._stop.is_set():
            try:
                item = self._read_subject()
            except EndOfStream:
                break
            self._subject_queue.put(item)
        self._subject_queue.close()

    def _read_subject(self) -> tuple[SubjectFrame, float]:
        frame = self.pipeline.times.run("subject", self.subject.read)
        return frame, time.perf_counter()

    def _next_subject(self) -> tuple[SubjectFrame, float] | None:
        """The next frame to shade: the newest waiting one of a paced source (None when none
        came in a quarter second), or one read now; :class:`Closed` when the subject ended."""
        if not self.subject.paced:
            try:
                return self._read_subject()
            except EndOfStream:
                raise Closed from None
        return self._subject_queue.get(timeout_s=0.25)

    def _shade_until_done(self) -> None:
        frames = self.settings.frames
        times = self.pipeline.times
        while not self._stop.is_set() and (frames is None or self.result.frames < frames):
            try:
                item = self._next_subject()
            except Closed:
                break
            if item is not None:
                self._shade(*item, times)
            now = time.perf_counter()
            if self.telemetry.due(now):
                self._tick(now)

    def _shade(self, frame: SubjectFrame, captured_s: float, times) -> None:
        lighting = self._lighting
        try:
            normals, relit = self.pipeline.shade(frame, lighting)
        except StationError as error:
            self.result.frames_skipped += 1
            self.telemetry.warn(f"skipped subject frame {frame.sequence}: {error}")
            return
        if self.result.exposure is None:
            self.result.exposure = auto_exposure(relit.linear_rgb, relit.mask)
        srgb8 = times.run("tonemap", lambda: tonemap_srgb8(relit.linear_rgb, self.result.exposure))
        shown = WallFrame(self.result.frames, relit.linear_rgb, srgb8, relit.mask, frame.sequence, captured_s)
        for worker in self._workers:
            if worker.wall.records_every_frame:
                worker.queue.put_wait(shown, worker.finished)  # even when stopping: it was shaded
            else:
                worker.queue.put(shown)
        self.result.frames += 1
        self.result.last = LastFrame(lighting, frame, normals, relit, srgb8)

    def _tick(self, now: float) -> None:
        record = self.telemetry.tick(now, self.result.frames, self._snapshot())
        for worker in self._workers:
            worker.wall.stats(record)

    def _snapshot(self) -> dict[str, Any]:
        lights = self._lighting.lights if self._lighting is not None else None
        return {
            "stage_ms": {name: round(ms, 2) for name, ms in self.pipeline.times.medians().items()},
            "lights": lights.count if lights else 0,
            "lights_sampled": lights.sampled_count if lights else 0,
            "exposures_s": list(self._exposures),
            "lighting_updates": self.result.lighting_updates,
            "camera": self._camera_state,
            "dropped": self._dropped(),
        }

    def _dropped(self) -> dict[str, int]:
        dropped = {"subject": self._subject_queue.dropped}
        dropped.update({worker.wall.name: worker.queue.dropped for worker in self._workers})
        return dropped

    def _finish(self) -> None:
        r = self.result
        r.dropped = self._dropped()
        r.shown = {worker.wall.name: worker.shown for worker in self._workers}
        r.latency_ms = self.telemetry.latency_ms()
        r.stage_ms = self.pipeline.times.medians()
        r.warnings = self.telemetry.warning_count
