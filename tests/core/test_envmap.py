"""The lat-long convention of station.core.envmap, checked against its written definition."""

import numpy as np
import pytest

from station.core.envmap import (
    directions_to_latlong,
    latlong_directions,
    latlong_solid_angles,
    sample_latlong,
)


def test_solid_angles_cover_the_sphere():
    for width, height in [(8, 4), (360, 180), (1024, 512)]:
        assert latlong_solid_angles(width, height).sum() == pytest.approx(4 * np.pi, rel=1e-12)


def test_landmark_directions_follow_the_documented_convention():
    dirs = latlong_directions(360, 180)
    # map centre: the probe camera's forward, -Z
    np.testing.assert_allclose(dirs[89:91, 179:181].mean(axis=(0, 1)), [0, 0, -1], atol=1e-3)
    # a quarter of the way from the left edge: -X; three quarters: +X
    np.testing.assert_allclose(dirs[89:91, 89:91].mean(axis=(0, 1)), [-1, 0, 0], atol=1e-3)
    np.testing.assert_allclose(dirs[89:91, 269:271].mean(axis=(0, 1)), [1, 0, 0], atol=1e-3)
    assert dirs[0, :, 1].min() > 0.999  # top row looks up (+Y)
    assert dirs[-1, :, 1].max() < -0.999
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-12)


def test_texel_centres_round_trip():
    width, height = 64, 32
    xy = directions_to_latlong(latlong_directions(width, height), width, height)
    jj, ii = np.mgrid[0:height, 0:width]
    np.testing.assert_allclose(xy[..., 0], ii, atol=1e-9)
    np.testing.assert_allclose(xy[..., 1], jj, atol=1e-9)


def test_sampling_at_texel_centres_returns_texels():
    rng = np.random.default_rng(1)
    env = rng.random((16, 32, 3))
    dirs = latlong_directions(32, 16)
    np.testing.assert_allclose(sample_latlong(env, dirs), env, atol=1e-9)
