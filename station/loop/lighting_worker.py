"""Site A's half of the live loop, in a thread of its own: capture a bracket, check it, light
it, and publish the lighting.

A camera that cycles exposures frame by frame (``[run] bracket``, :mod:`station.loop.frame_pump`)
is lit from its newest window as soon as the probe changes and every
``lighting_interval_s`` while it does not; any other camera gives a whole bracket per burst,
at most every ``lighting_interval_s``.

A bracket that fails its checks (:func:`station.hdr.bracket_check.bracket_problem`) or its
lighting is discarded with a warning, and the last good lighting stays published. A camera
that disconnects is reopened with exponential backoff while relighting goes on, logged once
per incident (a warning when it goes, an info line when it is back).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from station.core.errors import CameraDisconnected, EndOfStream, StationError
from station.core.frames import Bracket
from station.core.products import Lighting
from station.drivers.camera import Camera
from station.drivers.exposure_cycle import ExposureCycle
from station.hdr.bracket_check import bracket_problem
from station.hdr.frame_change import FrameChange
from station.loop.flicker_watch import FlickerWatch
from station.loop.frame_pump import FramePump
from station.loop.pipeline import LightingStages
from station.loop.reconnect import reopen_with_backoff
from station.loop.results import RunResult
from station.loop.settings import RunSettings
from station.loop.telemetry import Telemetry

__all__ = ["DISCARD_WAIT_S", "LightingWorker", "cycles"]

DISCARD_WAIT_S = 0.5
"""The longest the thread waits after a discarded bracket before it tries again."""


def cycles(settings: RunSettings, camera: Camera) -> bool:
    """Whether ``settings`` capture ``camera``'s brackets by an exposure cycle, not in bursts."""
    return settings.bracket == "cycle" or (settings.bracket == "auto" and camera.cycles_exposures)


class LightingWorker:
    """The lighting thread's body (:meth:`run`) and what it publishes: :attr:`latest`, the
    exposures it came from and the camera's state."""

    def __init__(
        self,
        camera: Camera,
        stages: LightingStages,
        settings: RunSettings,
        telemetry: Telemetry,
        result: RunResult,
        stop: threading.Event,
        on_lighting: Callable[[Lighting], None],
    ) -> None:
        self.camera, self.stages, self.settings = camera, stages, settings
        self.telemetry, self.result, self.stop = telemetry, result, stop
        self.on_lighting = on_lighting
        """Called with each good lighting, a reuse (``reused``: the last one confirmed) too."""
        self.latest: Lighting | None = None
        self.exposures: tuple[float, ...] = ()
        self.camera_state = "ok"
        self.lighting_time: float | None = None
        """Epoch seconds when the published lighting was last made or confirmed (a reused,
        unchanged bracket confirms it); None before the first."""
        self.flicker = FlickerWatch(stages.merge.response) if settings.flicker_watch else None
        """Mains flicker on the probe's frames (``[run] flicker_watch``; cycle mode only: a
        report costs 0.1–0.3 s, which only a camera that gives every frame makes worth it)."""
        self.ready = threading.Event()
        """Set once the first good lighting is published."""
        self.done = threading.Event()
        """Set when the camera has no more brackets (a finite recording ended)."""

    def run(self) -> None:
        if self.cycles:
            self._run_cycle()
        else:
            self._run_bursts()
        self.done.set()

    @property
    def cycles(self) -> bool:
        """Whether brackets come from an exposure cycle (``[run] bracket``), not bursts."""
        return cycles(self.settings, self.camera)

    def _run_bursts(self) -> None:
        """A whole bracket per capture, at most every ``lighting_interval_s``."""
        previous: Bracket | None = None
        while not self.stop.is_set():
            try:
                bracket = self.stages.times.run(
                    "capture", lambda: self.camera.capture_bracket(self.settings.exposures_s)
                )
            except EndOfStream:
                break
            except CameraDisconnected as error:
                self._reconnect(error)
                continue
            except StationError as error:  # a stale frame after an exposure change, say
                self._discard(f"a bracket from {self.camera.source_id} failed: {error}")
                continue
            if self._checked(bracket, previous):
                previous = bracket  # a later copy of it is stale, even if its lighting fails
                if self._light(bracket, time.time()):
                    self.stop.wait(self.settings.lighting_interval_s)

    def _run_cycle(self) -> None:
        """One exposure per frame: the newest window is lit as soon as the probe changed beyond
        ``change_threshold``, and every ``lighting_interval_s`` while it did not."""
        cycle = ExposureCycle(self.camera, self.settings.exposures_s)
        change = FrameChange(self.stages.merge.response)
        watch = self.flicker
        previous: Bracket | None = None
        pump: FramePump | None = None
        refresh_at = 0.0
        if watch is not None:
            watch.watch(cycle.requested, self.stop)
        try:
            while not self.stop.is_set():
                if pump is None:
                    listen = None if watch is None else watch.add
                    pump = FramePump(cycle, change, self.settings.change_threshold, listen).start()
                try:
                    bracket = pump.take(refresh_at, self.stop)
                except EndOfStream:
                    break
                except StationError as error:
                    pump.close()
                    pump = None
                    if isinstance(error, CameraDisconnected):
                        self._reconnect(error)
                        cycle.retarget(cycle.requested)  # frames from before the outage are gone
                        change = FrameChange(self.stages.merge.response)
                    else:
                        self._discard(f"a frame from {self.camera.source_id} failed: {error}")
                    continue
                if bracket is None:
                    break
                moved = None if watch is None else watch.moved()
                if moved is not None:
                    pump.retarget(moved)
                if self._checked(bracket, previous, window=True):
                    previous = bracket
                    if self._light(bracket, time.time()):
                        refresh_at = time.monotonic() + self.settings.lighting_interval_s
        finally:
            if pump is not None:
                pump.close()

    def _checked(self, bracket: Bracket, previous: Bracket | None, window: bool = False) -> bool:
        """Whether the bracket passes its checks (``window``: a sliding window of the cycle);
        a failure is discarded with a warning."""
        report = None if self.flicker is None else self.flicker.report
        problem = bracket_problem(bracket, previous, self.stages.merge.response, report, window=window)
        if problem is not None:
            self._discard(f"discarded a bracket from {self.camera.source_id}: {problem}")
        return problem is None

    def wait_for_first(self, failed: Callable[[], bool]) -> None:
        """Return once there is a lighting to relight with (or ``failed()``, or a stop); else
        say why not."""
        source = self.camera.source_id
        deadline = time.perf_counter() + self.settings.first_lighting_timeout_s
        while not self.ready.wait(0.05):
            if failed() or self.stop.is_set():
                return
            if self.done.is_set():
                raise StationError(f"{source} gave no usable bracket, so there is nothing to relight with")
            if time.perf_counter() > deadline:
                raise StationError(
                    f"{source} gave no usable bracket in {self.settings.first_lighting_timeout_s:.0f} s, "
                    "so there is nothing to relight with"
                )

    def stale(self, after_s: float) -> bool:
        """Whether the lighting shown is stale: no good bracket for ``after_s``."""
        lit = self.lighting_time
        return lit is not None and time.time() - lit > after_s

    def current(self) -> Lighting:
        """The latest good lighting (there is one once :attr:`ready` is set)."""
        if self.latest is None:
            raise RuntimeError("no lighting is published yet")
        return self.latest

    def _light(self, bracket: Bracket, captured_s: float) -> bool:
        """Light one checked bracket and publish the result; False when it was discarded."""
        try:
            report = None if self.flicker is None else self.flicker.report
            lighting = self.stages.light(bracket, captured_s, report)
        except StationError as error:
            self._discard(f"discarded a bracket from {self.camera.source_id}: {error}")
            return False
        self.latest = lighting
        self.lighting_time = time.time()
        self.exposures = bracket.exposures_s
        self.result.lighting_updates += 1
        self.result.lighting_reused += lighting.reused
        self.on_lighting(lighting)
        self.ready.set()
        return True

    def _discard(self, message: str) -> None:
        self.result.brackets_discarded += 1
        self.telemetry.warn(message)
        self.stop.wait(min(self.settings.lighting_interval_s, DISCARD_WAIT_S))

    def _reconnect(self, error: CameraDisconnected) -> None:
        """Reopen the camera with backoff until it answers or the loop stops."""
        self.camera_state = "disconnected"
        consequence = "relighting goes on with the last good lighting"
        name = self.camera.source_id
        if reopen_with_backoff(
            name, self.camera.reopen, error, self.settings, self.telemetry, self.stop, consequence
        ):
            self.result.camera_reconnects += 1
            self.camera_state = "ok"
