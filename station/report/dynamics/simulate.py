"""Site A's lighting thread replayed on the camera's own clock: which lighting reached Site B when.

The fake camera, unpaced, stamps frame k at k / fps of scene time, so a run here takes the
scene's 10 s in whatever time the stages need. The lighting thread is simulated around it
exactly as :class:`~station.loop.lighting_worker.LightingWorker` runs: in ``cycle`` mode
every frame is kept in the exposure window and tested for change, and while the thread is
busy with one bracket the frames go on arriving; in ``bursts`` mode the thread captures a
whole bracket, waiting out the exposure latency, then lights it, then waits
``lighting_interval_s``. The mains-flicker watch runs in cycle mode, as in the loop, its
report made every second (in the loop, on a thread of its own). A frame is ready one frame period after its
exposure starts. The stages are the real ones; each lighting update costs, in scene time, what it cost here in
wall-clock time (measured), or a fixed cost (``compute_s``, for tests, which must not depend
on this machine's speed). The simulated thread has a core to itself: on the live loop it
shares two with shading.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from station.core.errors import StationError
from station.core.frames import Bracket, Frame
from station.core.products import Lighting
from station.drivers.exposure_cycle import ExposureCycle
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.bracket_check import bracket_problem
from station.hdr.flicker import FlickerReport
from station.hdr.frame_change import FrameChange
from station.loop.flicker_watch import CHECK_S, FlickerWatch
from station.loop.lighting_worker import DISCARD_WAIT_S, cycles
from station.loop.pipeline import LightingStages
from station.loop.settings import RunSettings

__all__ = ["Timeline", "Update", "simulate"]


@dataclass(frozen=True)
class Update:
    """One lighting update: when it was ready (scene seconds), what it was lit from, its cost."""

    ready_s: float
    lighting: Lighting
    bracket: Bracket
    compute_s: float


@dataclass
class Timeline:
    """What the simulated lighting thread published over ``duration_s`` of scene time."""

    duration_s: float
    epoch_s: float
    """The camera timestamp of scene time 0."""
    updates: list[Update] = field(default_factory=list)
    discarded: list[str] = field(default_factory=list)
    """Why each discarded bracket was discarded."""

    def scene_s(self, frame: Frame) -> float:
        return frame.timestamp_s - self.epoch_s

    def shown(self, at_s: float) -> Update | None:
        """The newest update ready by ``at_s``."""
        ready = [u for u in self.updates if u.ready_s <= at_s]
        return ready[-1] if ready else None


def simulate(
    camera: FakeMirrorBallCamera,
    stages: LightingStages,
    run: RunSettings,
    duration_s: float,
    compute_s: float | None = None,
) -> Timeline:
    """Run the lighting thread of ``run``'s bracket mode over ``duration_s`` of scene time
    (the camera fresh: its first grab is scene time 0)."""
    first = camera.grab()
    timeline = Timeline(duration_s, first.timestamp_s)
    if cycles(run, camera):
        _cycle(camera, stages, run, timeline, compute_s)
    else:
        _bursts(camera, stages, run, timeline, compute_s)
    return timeline


def _light(
    stages: LightingStages,
    bracket: Bracket,
    ready_s: float,
    compute_s: float | None,
    timeline: Timeline,
    lighting_interval_s: float,
    flicker: FlickerReport | None = None,
) -> float:
    """Light the bracket, record the update and return when the thread is free again (a
    lighting that fails is a discard, as in the loop)."""
    start = time.perf_counter()
    try:
        lighting = stages.light(bracket, flicker=flicker)
    except StationError as error:
        timeline.discarded.append(str(error))
        return ready_s + min(lighting_interval_s, DISCARD_WAIT_S)
    cost = time.perf_counter() - start if compute_s is None else compute_s
    timeline.updates.append(Update(ready_s + cost, lighting, bracket, cost))
    return ready_s + cost


def _cycle(
    camera: FakeMirrorBallCamera,
    stages: LightingStages,
    run: RunSettings,
    timeline: Timeline,
    compute_s: float | None,
) -> None:
    period = 1.0 / camera.fps
    cycle = ExposureCycle(camera, run.exposures_s)
    change = FrameChange(stages.merge.response)
    free_s = refresh_s = now = 0.0
    watch = FlickerWatch(stages.merge.response) if run.flicker_watch else None
    watched_s = 0.0
    changed = False
    previous: Bracket | None = None
    while True:
        frame = cycle.step()
        now = timeline.scene_s(frame) + period
        if now > timeline.duration_s:
            return
        if watch is not None:
            watch.add(frame)
        moved = change.observe(frame)
        changed |= moved is not None and moved > run.change_threshold
        bracket = cycle.bracket()
        if now < free_s or bracket is None or not (changed or now >= refresh_s):
            continue
        changed = False
        change.mark()
        if watch is not None and now - watched_s >= CHECK_S:  # its own thread in the loop
            watch.refresh(cycle.requested)
            watched_s = now
        if watch is not None and (exposures := watch.moved()) is not None:
            cycle.retarget(exposures)
        report = None if watch is None else watch.report
        problem = bracket_problem(bracket, previous, stages.merge.response, report, window=True)
        if problem is not None:
            timeline.discarded.append(problem)
            free_s = now + min(run.lighting_interval_s, DISCARD_WAIT_S)
            continue
        previous = bracket
        free_s = _light(stages, bracket, now, compute_s, timeline, run.lighting_interval_s, report)
        refresh_s = free_s + run.lighting_interval_s


def _bursts(
    camera: FakeMirrorBallCamera,
    stages: LightingStages,
    run: RunSettings,
    timeline: Timeline,
    compute_s: float | None,
) -> None:
    period = 1.0 / camera.fps
    start_s = 0.0
    previous: Bracket | None = None
    now = period
    while now <= timeline.duration_s:
        if now < start_s:  # the thread waits; the camera streams on
            now = timeline.scene_s(camera.grab()) + period
            continue
        bracket = camera.capture_bracket(run.exposures_s)
        now = max(timeline.scene_s(f) for f in bracket.frames) + period
        if now > timeline.duration_s:
            return
        problem = bracket_problem(bracket, previous, stages.merge.response)
        if problem is not None:
            timeline.discarded.append(problem)
            start_s = now + min(run.lighting_interval_s, DISCARD_WAIT_S)
            continue
        previous = bracket
        start_s = _light(stages, bracket, now, compute_s, timeline, run.lighting_interval_s)
        start_s += run.lighting_interval_s
