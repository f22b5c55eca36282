"""Procedural and file environments for the fake camera."""

import numpy as np
import pytest

from station.core.envmap import directions_to_latlong, latlong_directions, latlong_solid_angles
from station.core.errors import StationError
from station.core.imageio import write_image
from station.drivers.environments import PANELS, SUN_DIRECTION, SUN_RADIUS_RAD, load_environment


@pytest.mark.parametrize("height", [8, 16, 32, 180, 512])
@pytest.mark.parametrize("sun", [1e4, 1e5, 1e6])
def test_sun_power_is_right_at_any_resolution(height, sun):
    """The sun carries radiance × disk solid angle whether it covers a texel or a hundred."""
    env = load_environment("sky", height, sun).astype(np.float64)
    sky_only = load_environment("sky", height, 0.0).astype(np.float64)
    power = ((env - sky_only)[..., 0] * latlong_solid_angles(2 * height, height)).sum()
    disk = 2 * np.pi * (1 - np.cos(SUN_RADIUS_RAD))
    assert power == pytest.approx(sun * disk, rel=1e-3)
    x, y = directions_to_latlong(SUN_DIRECTION, 2 * height, height)
    assert np.unravel_index(np.argmax(env[..., 0]), env.shape[:2]) == pytest.approx((y, x), abs=1.5)


def test_panels_glow_in_their_directions():
    env = load_environment("panels", 90)
    for colour, direction, radiance in PANELS:
        x, y = directions_to_latlong(direction / np.linalg.norm(direction), 180, 90)
        np.testing.assert_allclose(env[round(y), round(x) % 180], colour * radiance, rtol=1e-6)


def test_rainbow_spans_the_hues():
    env = load_environment("rainbow", 64)
    assert env.shape == (64, 128, 3) and np.all(env >= 0)
    dominant = np.argmax(env[32], axis=-1)
    assert set(dominant.tolist()) == {0, 1, 2}


def test_file_environment_round_trips_and_bad_files_are_refused(tmp_path):
    env = np.random.default_rng(0).random((8, 16, 3)).astype(np.float32)
    write_image(tmp_path / "env.exr", env)
    np.testing.assert_array_equal(load_environment(f"file:{tmp_path / 'env.exr'}"), env)
    write_image(tmp_path / "square.exr", env[:, :8])
    with pytest.raises(StationError, match="not a 2:1"):
        load_environment(f"file:{tmp_path / 'square.exr'}")
    env[0, 0, 0] = np.inf
    write_image(tmp_path / "inf.exr", env)
    with pytest.raises(StationError, match="NaN or inf"):
        load_environment(f"file:{tmp_path / 'inf.exr'}")
    with pytest.raises(StationError, match="does not exist"):
        load_environment(f"file:{tmp_path / 'none.exr'}")
    with pytest.raises(StationError, match="unknown environment"):
        load_environment("moon")


def test_real_probes_load_with_their_suns(shared_data):
    env = load_environment(f"file:{shared_data / 'probes' / 'sunset.exr'}")
    assert env.shape == (512, 1024, 3)
    assert env.max() / np.median(env) > 100


def test_rim_band_darkens_a_ring_around_the_forward_axis():
    env = load_environment("band:20,45", 90)
    dirs = latlong_directions(180, 90)
    angle = np.degrees(np.arccos(-dirs[..., 2]))
    ring, around = (angle > 21) & (angle < 44), (angle < 19) | (angle > 46)
    assert env[ring].max() * 25 < env[around].min()  # 50 times darker, less the room's gradient
    with pytest.raises(StationError, match="band:FROM,TO"):
        load_environment("band:20", 90)
    with pytest.raises(StationError, match="0 ≤ from < to ≤ 180"):
        load_environment("band:45,20", 90)
