"""The live capture-and-relight loop: lighting and subject in threads of their own.

    camera ─▶ lighting thread (LightingWorker): bracket → check → merge → unwrap → lights (+ map)
    or Site A ─▶ lighting thread (RemoteLightingWorker): message → check → complete
                                                              │ publishes the latest good lighting
    subject ─▶ reader thread ─▶ [queue] ─▶ shading (ShadingWorker, the calling thread):
               (paced sources only)          normals → relight → tone map
                                                              │
                                              [queue] ─▶ one thread per wall (WallWorker): show

Subject frames are always relit with the latest good lighting, so a slow or failing
bracket never stalls the wall. Queues are bounded and drop their oldest frame (counted as
dropped), so a consumer that falls behind sees the newest frame and latency stays bounded.
:class:`LiveLoop` only starts the workers, joins them and reports: the telemetry once a
period and the :class:`~station.loop.results.RunResult`, with start-up (up to the first relit
frame) apart from the warm frames after it. :meth:`LiveLoop.stop` (SIGTERM or Ctrl-C in the
CLI) or a KeyboardInterrupt ends the run cleanly: every wall shows what it was given, then
closes (the video is finalised, the last PNG whole).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from station.core.errors import StationError
from station.core.products import Lighting
from station.drivers.camera import Camera, DepthSource
from station.loop.lighting_worker import LightingWorker
from station.loop.pipeline import Pipeline
from station.loop.results import RunResult
from station.loop.settings import RunSettings
from station.loop.shading_worker import ShadingWorker
from station.loop.sites.remote_worker import MessageSource, RemoteLightingWorker
from station.loop.telemetry import Telemetry
from station.loop.wall_worker import WallWorker
from station.walls import Wall

__all__ = ["LightingFeed", "LiveLoop"]


class LightingFeed(Protocol):
    """What the loop needs of its lighting thread, local (:class:`LightingWorker`) or remote
    (:class:`RemoteLightingWorker`)."""

    latest: Lighting | None
    exposures: tuple[float, ...]
    camera_state: str
    lighting_time: float | None
    ready: threading.Event

    def run(self) -> None: ...
    def wait_for_first(self, failed: Callable[[], bool]) -> None: ...
    def current(self) -> Lighting: ...
    def stale(self, after_s: float) -> bool: ...


class LiveLoop:
    """The threads of one run, from :meth:`run` until the subject ends, ``frames`` or a stop."""

    def __init__(
        self,
        lighting: Camera | MessageSource,
        subject: DepthSource,
        walls: Sequence[Wall],
        pipeline: Pipeline,
        settings: RunSettings,
        telemetry: Telemetry,
        *,
        startup: dict[str, float] | None = None,
        started_at: float | None = None,
    ) -> None:
        """``lighting``: this station's probe camera, or Site A's messages; ``startup``: seconds
        already spent starting (opening, the pipeline), by step; ``started_at``: the
        ``time.perf_counter()`` when that began (default: :meth:`run`)."""
        self.pipeline = pipeline
        self.settings = settings
        self.telemetry = telemetry
        self.result = RunResult(startup=dict(startup or {}))
        self._started_at = started_at
        self._began = self._lit_at = 0.0
        self._errors: list[BaseException] = []
        self._stop = threading.Event()
        self._walls = [
            WallWorker(wall, telemetry, pipeline.times, self._errors, self._stop, settings.record_frames)
            for wall in walls
        ]
        self._remote: RemoteLightingWorker | None = None
        self._lighting: LightingFeed
        if isinstance(lighting, Camera):
            if pipeline.lighting is None:
                raise StationError("a loop with a camera needs a pipeline made with its calibration")
            self._lighting = LightingWorker(
                lighting, pipeline.lighting, settings, telemetry, self.result, self._stop, self._show_lighting
            )
        else:
            self._lighting = self._remote = RemoteLightingWorker(
                lighting,
                pipeline.settings,
                pipeline.times,
                telemetry,
                self.result,
                self._stop,
                self._show_lighting,
            )
        self._shading = ShadingWorker(
            subject, pipeline, self.settings, self.telemetry, self.result, self._stop, self._walls
        )
        self._threads = [
            threading.Thread(target=self._guarded(self._lighting.run), name="lighting", daemon=True)
        ]
        if subject.paced:
            self._threads.append(
                threading.Thread(target=self._guarded(self._shading.read_ahead), name="subject", daemon=True)
            )

    def stop(self, reason: str | None = None) -> None:
        """End the run soon, cleanly (safe from a signal handler or another thread); ``reason``
        (``"interrupt"``, ``"terminate"``) marks the result as stopped early."""
        if reason is not None and self.result.stopped_by is None:
            self.result.stopped_by = reason
        self._stop.set()

    def run(self) -> RunResult:
        for wall in self._walls:
            wall.thread.start()
        start = time.perf_counter()
        self._began = start if self._started_at is None else self._started_at
        try:
            self._threads[0].start()
            self._lighting.wait_for_first(failed=lambda: bool(self._errors))
            self._lit_at = time.perf_counter()
            if self._lighting.ready.is_set():
                self.result.startup["first_lighting"] = self._lit_at - start
            if not self._stop.is_set():
                for thread in self._threads[1:]:
                    thread.start()
                self._shading.run(self._lighting.current, self._tick, self._warm)
        except KeyboardInterrupt:
            self.stop("interrupt")
        finally:
            self._join()
            self.result.elapsed_s = time.perf_counter() - self._began
            self._finish()
        if self._errors:
            raise self._errors[0]
        return self.result

    def _join(self) -> None:
        self._stop.set()
        self._shading.queue.close()
        for thread in self._threads:
            if thread.ident is not None:  # started
                thread.join(timeout=5)
        for wall in self._walls:
            wall.queue.close()
        for wall in self._walls:
            wall.thread.join(timeout=30)

    def _guarded(self, body: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                body()
            except BaseException as error:
                self._errors.append(error)
                self._stop.set()

        return run

    def _show_lighting(self, lighting: Lighting) -> None:
        if lighting.reused:  # the same lighting confirmed: nothing new to show
            return
        for wall in self._walls:
            wall.wall.lighting(lighting)

    def _warm(self, now: float) -> None:
        """The first frame is relit: start-up ends, and the telemetry's fps counts from here."""
        startup = self.result.startup
        startup["first_frame"] = now - self._lit_at
        startup["total"] = now - self._began
        self.telemetry.restart(now, self.result.frames)

    def _tick(self, now: float) -> None:
        record = self.telemetry.tick(now, self.result.frames, self._snapshot())
        for wall in self._walls:
            wall.wall.stats(record)

    def _snapshot(self) -> dict[str, Any]:
        latest = self._lighting.latest
        lights = latest.lights if latest is not None else None
        lit = self._lighting.lighting_time
        age = None if lit is None else max(time.time() - lit, 0.0)
        remote = {} if self._remote is None else {"site_a": self._remote.report()}
        return {
            "stage_ms": {name: round(ms, 2) for name, ms in self.pipeline.times.medians().items()},
            "lights": lights.count if lights else 0,
            "lights_sampled": lights.sampled_count if lights else 0,
            "exposures_s": list(self._lighting.exposures),
            "lighting_updates": self.result.lighting_updates,
            "camera": self._lighting.camera_state,
            "lighting_time": lit,
            "lighting_age_s": None if age is None else round(age, 2),
            "lighting_stale": self._lighting.stale(self.settings.stale_after_s),
            "warm": self._shading.warm_at is not None,
            "startup_s": None if self.result.startup_s is None else round(self.result.startup_s, 3),
            "dropped": self._dropped(),
            **remote,
        }

    def _dropped(self) -> dict[str, int]:
        dropped = {"subject": self._shading.queue.dropped}
        dropped.update({wall.wall.name: wall.queue.dropped for wall in self._walls})
        return dropped

    def _finish(self) -> None:
        r = self.result
        r.dropped = self._dropped()
        r.shown = {wall.wall.name: wall.shown for wall in self._walls}
        r.latency_ms = self.telemetry.latency_ms()
        r.stage_ms = self.pipeline.times.medians()
        r.first_ms = dict(self.pipeline.times.first_ms)
        r.warnings = self.telemetry.warning_count
        if self._remote is not None:
            r.site_a = self._remote.report()
        r.last = self._shading.last_frame()
        shading = self._shading
        warm_at, ended_at = shading.warm_at, shading.ended_at
        if warm_at is not None and ended_at is not None:
            r.warm_frames, r.warm_s = r.frames - 1, ended_at - warm_at
            if r.warm_s > 0:
                r.cores_used = (shading.ended_cpu_s - shading.warm_cpu_s) / r.warm_s
