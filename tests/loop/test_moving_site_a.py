"""The live loop on a Site A that moves: exposures cycled frame by frame, lit when the probe
changes, a dropout mid-cycle recovered; and the lighting thread's timing, on the scene's clock."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.sources import open_camera, open_subject
from station.loop.pipeline import LightingStages, WarmStageTimes
from station.loop.settings import RunSettings, Settings
from station.loop.telemetry import Telemetry
from station.report.dynamics.cases import BRACKET_S
from station.report.dynamics.measures import latencies, wall_series
from station.report.dynamics.simulate import simulate
from station.report.dynamics.wall import Wall
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT
from tests.loop.test_live import SETTINGS, RecordingWall, _loop

COMPUTE_S = 0.040
"""A lighting update's cost in the simulated tests: this machine's order, fixed so that no
test depends on its speed."""
LATENCY_BOUND_S = 0.200
"""The issue's aim for the step-to-wall latency at p50, held here at every step."""


def test_a_paced_moving_camera_cycles_exposures_and_is_lit_as_the_lamp_steps():
    camera = open_camera(f"{SMALL_CAMERA}&step_at_s=0.6&step_period_s=0.6&latency=1")
    assert camera.cycles_exposures
    wall = RecordingWall()
    with camera, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(camera, subject, [wall], Telemetry(period_s=0.1), exposures_s=BRACKET_S, seconds=2.4)
        result = loop.run()
    # Each step (about three in the run) is seen at once, not after the 1 s refresh: more
    # lightings than refreshes and steps together would give, none of them discarded.
    assert result.lighting_updates >= 5
    assert result.brackets_discarded == 0
    assert all(np.isfinite(f.linear_rgb).all() for f in wall.frames)


def test_a_dropout_in_the_cycle_is_reconnected_and_the_cycle_goes_on(station_log):
    camera = open_camera(f"{SMALL_CAMERA}&sun_speed_deg_s=20&dropout_at_s=0.4&dropout_s=0.5")
    wall = RecordingWall()
    with camera, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(camera, subject, [wall], Telemetry(period_s=0.1), lighting_interval_s=0.1, seconds=2.0)
        result = loop.run()
    assert result.camera_reconnects == 1
    back = [r.created for r in station_log.records if "reconnected after" in r.getMessage()]
    assert len(back) == 1
    # Lit again after the reconnection: the cycle went on with a new frame thread.
    since = time.perf_counter() - time.time()  # the log's epoch clock on perf_counter's
    assert any(t > back[0] + since for t in wall.lit_at)


def _stages(camera: FakeMirrorBallCamera, settings: Settings) -> LightingStages:
    return LightingStages(camera.factory_calibration(), settings, WarmStageTimes())


def _settings(bracket: str) -> Settings:
    return replace(SETTINGS, run=RunSettings(bracket=bracket, exposures_s=BRACKET_S))


@pytest.mark.parametrize("bracket", ["cycle", "bursts"])
def test_a_lamp_step_reaches_the_wall_within_the_bound_only_with_the_cycle(bracket):
    options = {"width": 128, "height": 128, "supersample": 1, "env_height": 64}
    camera = FakeMirrorBallCamera(pace=False, step_at_s=0.5, step_period_s=0.5, **options)
    settings = _settings(bracket)
    timeline = simulate(camera, _stages(camera, settings), settings.run, 3.6, COMPUTE_S)
    wall = Wall(camera, settings.material, settings.relight, size=32, env_height=32)
    start = timeline.updates[0].ready_s + 1 / 60
    series = wall_series(timeline, lambda u: wall.shown(u.lighting), wall.truth, 60.0, start)
    found = latencies(series, camera.step_times(timeline.duration_s))
    assert len(found) >= 5
    if bracket == "cycle":
        # The frame after the step, the next frame that measures the lamp (up to a cycle of 4
        # frames later), one update and one wall frame: ~110–240 ms by the step's phase.
        assert np.median(found) <= LATENCY_BOUND_S and max(found) <= 0.3
    else:  # a burst of 8 frames, lit, then a 1 s wait: most steps wait for the next burst
        assert np.median(found) > LATENCY_BOUND_S


def test_a_still_scene_gives_the_wall_no_flicker():
    options = {"width": 128, "height": 128, "supersample": 1, "env_height": 64}
    camera = FakeMirrorBallCamera(pace=False, **options)
    settings = _settings("cycle")
    settings = replace(settings, run=replace(settings.run, lighting_interval_s=0.1))
    timeline = simulate(camera, _stages(camera, settings), settings.run, 2.0, COMPUTE_S)
    assert len(timeline.updates) >= 10  # lit again and again, the lights reused or filtered
    wall = Wall(camera, settings.material, settings.relight, size=32, env_height=32)
    start = timeline.updates[0].ready_s + 1 / 60
    series = wall_series(timeline, lambda u: wall.shown(u.lighting), wall.truth, 60.0, start)
    assert series.excess_flicker() <= 0.002  # the aim: 0.2% RMS
