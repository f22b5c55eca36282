"""The moving scenes and the station's settings the dynamics benchmark crosses.

Each scene is the fake mirror-ball camera (400², 10-bit, with noise, the sky with its sun at
1e4× the zenith) with one kind of motion; each preset is a set of the settings a site can
choose. ``before`` is the station as it was before any of this: a burst per bracket once a
second, no temporal filter, lights cut afresh, no deghosting.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from station.bench.dynamics.measures import flicker_spread, ghosting, latencies, wall_series
from station.bench.dynamics.simulate import simulate
from station.bench.dynamics.wall import Wall
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.loop.pipeline import LightingStages, WarmStageTimes
from station.loop.settings import Settings

__all__ = ["BRACKET_S", "PRESETS", "SCENES", "Case", "Scene", "measure"]

BRACKET_S = (1 / 30, 1 / 480, 1 / 7680, 1 / 122880)
"""The 4-exposure bracket of the aims: 1/30 s down to 8 µs, four stops apart."""
WALL_FPS = 60.0


@dataclass(frozen=True)
class Scene:
    """A moving scene: the fake's options, what it is measured for and how long it runs."""

    name: str
    options: dict[str, Any]
    measures: tuple[str, ...]
    seconds: float


SCENES = {
    "still": Scene("still", {}, ("flicker", "nrmse"), 6.0),
    "step": Scene("step", {"step_at_s": 1.5, "step_period_s": 1.0}, ("latency", "nrmse"), 12.0),
    "sun": Scene("sun", {"sun_speed_deg_s": 5.0}, ("flicker", "nrmse"), 6.0),
    "dimming": Scene("dimming", {"dim_per_s": 0.1}, ("flicker", "nrmse"), 6.0),
    "occluder": Scene(
        "occluder", {"occluder_speed_px_s": 400.0, "occluder_width_px": 40}, ("ghosting",), 4.0
    ),
    "mains 100 Hz": Scene(
        "mains 100 Hz", {"lamp": True, "flicker_hz": 100.0, "flicker_depth": 0.5}, ("mains",), 6.0
    ),
    "mains 120 Hz": Scene(
        "mains 120 Hz", {"lamp": True, "flicker_hz": 120.0, "flicker_depth": 0.5}, ("mains",), 6.0
    ),
}


def _before(settings: Settings) -> Settings:
    return replace(
        settings,
        run=replace(settings.run, bracket="bursts", lighting_interval_s=1.0),
        temporal=replace(settings.temporal, smoothing_s=0.0),
        lights=replace(settings.lights, coherent=False),
        merge=replace(settings.merge, deghost=False),
    )


def _after(settings: Settings) -> Settings:
    return replace(settings, run=replace(settings.run, bracket="cycle"))


PRESETS = {"before": _before, "after": _after}
"""Preset name → the settings it makes from the defaults (with the bench's bracket)."""


@dataclass(frozen=True)
class Case:
    """One scene under one set of settings."""

    scene: Scene
    label: str
    settings: Settings


def measure(case: Case, compute_s: float | None = None, seconds: float | None = None) -> dict[str, Any]:
    """The case's figures (see :mod:`station.bench.dynamics.measures`)."""
    scene, settings = case.scene, case.settings
    camera = FakeMirrorBallCamera(pace=False, **scene.options)
    stages = LightingStages(camera.factory_calibration(), settings, WarmStageTimes())
    stages.light(camera.capture_bracket(settings.run.exposures_s))  # OpenCL builds: start-up, not a cost
    stages.forget()
    camera = FakeMirrorBallCamera(pace=False, **scene.options)
    timeline = simulate(camera, stages, settings.run, seconds or scene.seconds, compute_s)
    row: dict[str, Any] = {
        "scene": scene.name,
        "settings": case.label,
        "updates": len(timeline.updates),
        "discarded": len(timeline.discarded),
    }
    if not timeline.updates:  # every bracket discarded: nothing reached the wall
        return row
    row["update_ms"] = 1e3 * float(np.median([u.compute_s for u in timeline.updates]))
    if {"latency", "flicker", "nrmse", "mains"} & set(scene.measures):
        wall = Wall(camera, settings.material, settings.relight)
        start = timeline.updates[0].ready_s + 1.0 / WALL_FPS
        series = wall_series(timeline, lambda u: wall.shown(u.lighting), wall.truth, WALL_FPS, start)
        if "latency" in scene.measures:
            found = latencies(series, camera.step_times(timeline.duration_s))
            row["latency_p50_ms"] = 1e3 * float(np.percentile(found, 50))
            row["latency_p99_ms"] = 1e3 * float(np.percentile(found, 99))
            row["steps"] = len(found)
        if "flicker" in scene.measures:
            row["excess_flicker"] = series.excess_flicker()
        if "nrmse" in scene.measures:
            row["moving_nrmse"] = series.moving_nrmse()
        if "mains" in scene.measures:
            row["merged_spread"], row["map_spread"] = flicker_spread(timeline, camera)
            row["wall_change_max"] = series.largest_change()
    if "ghosting" in scene.measures:
        row["ghost_error"], row["ghost_pixels"] = ghosting(timeline, camera)
    return row
