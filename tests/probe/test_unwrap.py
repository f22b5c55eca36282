"""The unwrap stage against the fake camera's true environment."""

import numpy as np
import pytest

from station.core.envmap import latlong_directions, sample_latlong
from station.core.errors import StationError
from station.core.products import HdrImage
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.unwrap import EnvmapSettings, UnwrapStage

PROBE = {"width": 160, "height": 160, "env_height": 128, "supersample": 2}


def test_unwrap_of_true_radiance_gives_the_true_environment():
    camera = FakeMirrorBallCamera(**PROBE, env="panels", noise=False)
    t = camera.truth
    stage = UnwrapStage(t.ball, t.intrinsics, EnvmapSettings(180, 90))
    env = stage(HdrImage(t.radiance, np.zeros(t.radiance.shape, bool), np.zeros(t.radiance.shape, bool), 0))
    expected = sample_latlong(t.environment, latlong_directions(180, 90))
    cone = np.arccos(np.clip(latlong_directions(180, 90) @ t.ball.axis, -1, 1))
    away = cone > t.ball.blind_cone_half_angle_rad + np.radians(25)  # keep off the magnified rim
    error = np.abs(env.radiance - expected)[away] / np.maximum(expected[away], 1e-3)
    assert np.median(error) < 0.01
    # the blind cone is flagged and filled with something finite
    blind = cone < t.ball.blind_cone_half_angle_rad * 0.9
    assert not env.valid[blind].any() and env.valid[~blind & away].all()
    assert np.all(np.isfinite(env.radiance))


def test_unwrap_refuses_a_probe_of_the_wrong_size():
    t = FakeMirrorBallCamera(**PROBE).truth
    stage = UnwrapStage(t.ball, t.intrinsics)
    small = np.zeros((10, 10, 3), np.float32)
    with pytest.raises(StationError, match="probe image is 10×10"):
        stage(HdrImage(small, small > 0, small > 0, 0))


@pytest.mark.parametrize(
    "width, supersample, message",
    [
        (1_000_000, None, "1000000 texels wide is wider than the 4096 allowed"),
        (8192, None, "wider than the 4096 allowed"),
        (1024, 8, "supersampling 8 of a 1024-texel-wide map makes a grid wider than the 4096"),
    ],
)
def test_a_map_larger_than_the_stated_limit_is_refused(width, supersample, message):
    with pytest.raises(StationError, match=message):
        EnvmapSettings(width, width // 2, supersample)


def test_the_automatic_supersampling_keeps_the_grid_within_the_limit(monkeypatch):
    from station.probe import unwrap

    t = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1).truth
    assert UnwrapStage(t.ball, t.intrinsics, EnvmapSettings(16, 8)).k == 4  # a 58-px ball on 8 rows
    monkeypatch.setattr(unwrap, "MAX_GRID_WIDTH", 32)
    assert UnwrapStage(t.ball, t.intrinsics, EnvmapSettings(16, 8)).k == 2
