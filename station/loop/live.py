"""The live capture-and-relight loop: lighting and subject in threads of their own.

    camera ─▶ lighting thread (LightingWorker): bracket → check → merge → unwrap → lights (+ map)
                                                              │ publishes the latest good lighting
    subject ─▶ reader thread ─▶ [queue] ─▶ shading (ShadingWorker, the calling thread):
               (paced sources only)          normals → relight → tone map
                                                              │
                                              [queue] ─▶ one thread per wall (WallWorker): show

Subject frames are always relit with the latest good lighting, so a slow or failing
bracket never stalls the wall. Queues are bounded and drop their oldest frame (counted as
dropped), so a consumer that falls behind sees the newest frame and latency stays bounded.
:class:`LiveLoop` only starts the workers, joins them and reports: the telemetry once a
period and the :class:`~station.loop.results.RunResult`. :meth:`LiveLoop.stop` (SIGTERM in the
CLI) or Ctrl-C ends the run cleanly: every wall shows what it was given, then closes (the
video is finalised, the last PNG whole).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from station.core.products import Lighting
from station.drivers.camera import Camera, DepthSource
from station.loop.lighting_worker import LightingWorker
from station.loop.pipeline import Pipeline
from station.loop.results import RunResult
from station.loop.settings import RunSettings
from station.loop.shading_worker import ShadingWorker
from station.loop.telemetry import Telemetry
from station.loop.wall_worker import WallWorker
from station.walls import Wall

__all__ = ["LiveLoop"]


class LiveLoop:
    """The threads of one run, from :meth:`run` until the subject ends, ``frames`` or a stop."""

    def __init__(
        self,
        camera: Camera,
        subject: DepthSource,
        walls: Sequence[Wall],
        pipeline: Pipeline,
        settings: RunSettings,
        telemetry: Telemetry,
    ) -> None:
        self.pipeline = pipeline
        self.settings = settings
        self.telemetry = telemetry
        self.result = RunResult()
        self._errors: list[BaseException] = []
        self._stop = threading.Event()
        self._walls = [WallWorker(wall, self.telemetry, pipeline.times, self._errors) for wall in walls]
        self._lighting = LightingWorker(
            camera, pipeline, self.settings, self.telemetry, self.result, self._stop, self._show_lighting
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

    def stop(self) -> None:
        """End the run soon, cleanly (safe from a signal handler or another thread)."""
        self._stop.set()

    def run(self) -> RunResult:
        for wall in self._walls:
            wall.thread.start()
        start = time.perf_counter()
        try:
            self._threads[0].start()
            self._lighting.wait_for_first(failed=lambda: bool(self._errors))
            for thread in self._threads[1:]:
                thread.start()
            self._shading.run(self._lighting.current, self._tick)
        except KeyboardInterrupt:
            self.result.interrupted = True
        finally:
            self._join()
            self.result.elapsed_s = time.perf_counter() - start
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
        for wall in self._walls:
            wall.wall.lighting(lighting)

    def _tick(self, now: float) -> None:
        record = self.telemetry.tick(now, self.result.frames, self._snapshot())
        for wall in self._walls:
            wall.wall.stats(record)

    def _snapshot(self) -> dict[str, Any]:
        latest = self._lighting.latest
        lights = latest.lights if latest is not None else None
        return {
            "stage_ms": {name: round(ms, 2) for name, ms in self.pipeline.times.medians().items()},
            "lights": lights.count if lights else 0,
            "lights_sampled": lights.sampled_count if lights else 0,
            "exposures_s": list(self._lighting.exposures),
            "lighting_updates": self.result.lighting_updates,
            "camera": self._lighting.camera_state,
            "dropped": self._dropped(),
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
        r.warnings = self.telemetry.warning_count
