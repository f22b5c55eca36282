"""The moving scenes and the station's settings the dynamics benchmark crosses.

Each scene is the fake mirror-ball camera (400², 10-bit, with noise, the sky with its sun at
1e4× the zenith) with one kind of motion; each preset is a set of the settings a site can
choose. ``before`` is the station as it was before any of this: a burst per bracket once a
second, no temporal filter, lights cut afresh, no deghosting.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from station.drivers.fake_camera import FakeMirrorBallCamera
from station.loop.pipeline import LightingStages, WarmStageTimes
from station.loop.settings import Settings
from station.report.dynamics.measures import flicker_spread, ghosting, latencies, wall_series
from station.report.dynamics.simulate import simulate
from station.report.dynamics.wall import Wall

__all__ = [
    "BRACKET_S",
    "PRESETS",
    "SCENES",
    "Case",
    "Scene",
    "base_settings",
    "comparison",
    "measure",
    "sweeps",
]

BRACKET_S = (1 / 30, 1 / 480, 1 / 7680, 1 / 122880)
"""The 4-exposure bracket of the aims: 1/30 s down to 8 µs, four stops apart."""
WALL_FPS = 60.0
MAINS_FROM_S = 1.5
"""Mains flicker is measured from here on: the flicker watch's first report comes after a
second of frames (:data:`~station.loop.flicker_watch.CHECK_S`); before it the lamp pulses as
it did before any of this, and the first second is start-up."""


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
    """The case's figures (see :mod:`station.report.dynamics.measures`)."""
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
        if "mains" in scene.measures:
            start = max(start, MAINS_FROM_S)
        series = wall_series(timeline, lambda u: wall.shown(u.lighting), wall.truth, WALL_FPS, start)
        if "latency" in scene.measures:
            found = latencies(series, camera.step_times(timeline.duration_s))
            # "higher": no interpolation towards a step never reached (inf), which is then shown
            row["latency_p50_ms"] = 1e3 * float(np.percentile(found, 50, method="higher"))
            row["latency_p99_ms"] = 1e3 * float(np.percentile(found, 99, method="higher"))
            row["missed"] = f"{sum(not np.isfinite(value) for value in found)} of {len(found)}"
        if "flicker" in scene.measures:
            row["excess_flicker"] = series.excess_flicker()
        if "nrmse" in scene.measures:
            row["moving_nrmse"] = series.moving_nrmse()
        if "mains" in scene.measures:
            row["merged_spread"], row["map_spread"] = flicker_spread(timeline, camera, MAINS_FROM_S)
            row["wall_change_max"] = series.largest_change()
    if "ghosting" in scene.measures:
        row["ghost_error"], row["ghost_share"], row["ghost_pixels"] = ghosting(timeline, camera)
    return row


def base_settings() -> Settings:
    """The defaults with the bench's bracket."""
    settings = Settings()
    return replace(settings, run=replace(settings.run, exposures_s=BRACKET_S))


def _tune(settings: Settings, section: str, **values: Any) -> Settings:
    return replace(settings, **{section: replace(getattr(settings, section), **values)})


def comparison(scenes: Iterable[str]) -> list[Case]:
    """Each of ``scenes`` before and after."""
    base = base_settings()
    return [Case(SCENES[name], label, make(base)) for name in scenes for label, make in PRESETS.items()]


def sweeps(scenes: set[str], quick: bool) -> list[Case]:
    """The settings a site can choose, each on the scenes it is about (of ``scenes``)."""
    after = PRESETS["after"](base_settings())
    cases = []
    intervals = (0.0, 1.0) if quick else (0.0, 0.25, 1.0)
    reuses = (0.0, 0.03) if quick else (0.0, 0.03, 0.1)
    for name in ("step", "sun", "still"):
        for interval in intervals:
            for reuse in reuses:
                tuned = _tune(
                    _tune(after, "run", lighting_interval_s=interval), "lights", reuse_threshold=reuse
                )
                cases.append(Case(SCENES[name], f"interval {interval:g} s, reuse {reuse:g}", tuned))
    for name in ("step", "sun", "still"):
        for smoothing in (0.0, 0.1, 0.5) if not quick else (0.0, 0.5):
            label = f"smoothing {smoothing:g} s"
            cases.append(Case(SCENES[name], label, _tune(after, "temporal", smoothing_s=smoothing)))
    points = _tune(after, "relight", diffuse="lights", specular="lights")
    for name in ("still", "sun"):
        for coherent in (False, True):
            label = f"point lights, {'coherent' if coherent else 'fresh'}"
            cases.append(Case(SCENES[name], label, _tune(points, "lights", coherent=coherent)))
    cases.append(Case(SCENES["occluder"], "after, no deghosting", _tune(after, "merge", deghost=False)))
    busy = _tune(_tune(after, "run", lighting_interval_s=0.0), "lights", reuse_threshold=0.0)
    for name in ("mains 100 Hz", "mains 120 Hz"):
        cases.append(Case(SCENES[name], "interval 0 s, reuse 0", busy))
        unwatched = _tune(_tune(busy, "run", flicker_watch=False), "temporal", smoothing_s=0.0)
        cases.append(Case(SCENES[name], "interval 0 s, reuse 0, no flicker watch or filter", unwatched))
    return [case for case in cases if case.scene.name in scenes]
