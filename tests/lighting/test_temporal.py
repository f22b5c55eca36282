"""The temporal filter against known maps: noise smoothed, steps passed at once, nothing invented."""

from __future__ import annotations

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.products import EnvironmentMap
from station.drivers.environments import load_environment
from station.lighting.temporal import TemporalFilter, TemporalSettings

HEIGHT = 64
NOISE = 0.03
"""Per-texel relative noise of each measured map: about a 10-bit camera's in dim texels."""


def _env(radiance: np.ndarray) -> EnvironmentMap:
    solid = latlong_solid_angles(2 * HEIGHT, HEIGHT)
    return EnvironmentMap(radiance.astype(np.float32), np.ones(solid.shape, bool), solid, 0)


def _measured(truth: np.ndarray, rng: np.random.Generator) -> EnvironmentMap:
    return _env(truth * (1.0 + NOISE * rng.standard_normal(truth.shape)))


@pytest.fixture(scope="module")
def sky() -> np.ndarray:
    return load_environment("sky", HEIGHT, sun=100.0).astype(np.float64)


def test_a_still_scene_comes_out_with_less_noise_and_no_bias(sky):
    rng = np.random.default_rng(1)
    temporal = TemporalFilter(TemporalSettings(smoothing_s=0.2))
    raw, smoothed = [], []
    for k in range(90):  # 3 s of updates at 30 Hz
        env = _measured(sky, rng)
        raw.append(env.radiance)
        smoothed.append(temporal(env, k / 30).radiance)
    raw_jitter = np.sqrt(np.mean(np.diff(raw[30:], axis=0) ** 2))
    smooth_jitter = np.sqrt(np.mean(np.diff(smoothed[30:], axis=0) ** 2))
    # A running mean of time constant 6 updates leaves sqrt(α / (2 − α)) ≈ 0.28 of the noise.
    assert smooth_jitter < 0.4 * raw_jitter
    bias = np.mean(smoothed[30:], axis=0).sum() / sky.sum() - 1.0
    assert abs(bias) < 2e-3
    assert temporal.passed < 0.05


def test_a_lamp_switched_on_passes_at_once(sky):
    rng = np.random.default_rng(2)
    temporal = TemporalFilter(TemporalSettings(smoothing_s=0.5))
    for k in range(30):
        temporal(_measured(sky, rng), k / 30)
    lit = sky.copy()
    lit[8:16, 40:56] += 20.0  # a lamp: 2 × 2 blocks of 8 texels, 20× the sky
    out = temporal(_measured(lit, rng), 30 / 30).radiance
    region = (slice(8, 16), slice(40, 56))
    assert abs(out[region].sum() / lit[region].sum() - 1.0) < 0.05
    far = (slice(40, 64), slice(0, 128))  # the ground, which did not change, is still smoothed
    assert abs(out[far].sum() / sky[far].sum() - 1.0) < 0.01


def test_a_slow_drift_follows_within_its_time_constant(sky):
    rng = np.random.default_rng(3)
    temporal = TemporalFilter(TemporalSettings(smoothing_s=0.2))
    for k in range(60):
        scale = 1.0 - 0.1 * k / 30  # 10% a second
        out = temporal(_measured(sky * scale, rng), k / 30).radiance
    # A running mean lags a ramp by its time constant: 0.2 s × 10%/s = 2%.
    assert out.sum() / (sky.sum() * (1.0 - 0.1 * 59 / 30)) - 1.0 == pytest.approx(0.02, abs=0.01)


def test_no_smoothing_and_time_going_back_give_the_map_as_measured(sky):
    rng = np.random.default_rng(4)
    off = TemporalFilter(TemporalSettings(smoothing_s=0.0))
    env = _measured(sky, rng)
    assert off(env, 0.0) is env
    temporal = TemporalFilter()
    temporal(_measured(sky, rng), 5.0)
    again = _measured(sky, rng)
    np.testing.assert_array_equal(temporal(again, 1.0).radiance, again.radiance)  # a replay looped


@pytest.mark.parametrize(
    ("values", "words"),
    [
        ({"smoothing_s": -1.0}, "smoothing_s = -1.0 must be finite and not negative"),
        ({"smoothing_s": float("nan")}, "smoothing_s = nan"),
        ({"pass_sigma": 1.0}, "pass_sigma = 1.0 must be finite and above 2"),
    ],
)
def test_bad_settings_are_refused_in_one_sentence(values, words):
    with pytest.raises(StationError, match=words):
        TemporalSettings(**values)
