"""Render the ball with the fake camera, unwrap it, and compare with the true environment.

Irradiance is compared over the directions the ball shows (outside the blind cone), at
2000 random normals, against the exact integral over the true map's own texels.
"""

import cv2
import numpy as np
import pytest

from station.core.envmap import latlong_directions, latlong_solid_angles, sample_latlong
from station.core.frames import Intrinsics
from station.core.products import HdrImage
from station.drivers.environments import SUN_DIRECTION
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.unwrap import EnvmapSettings, UnwrapStage
from station.report.accuracy import sun_error_deg

NORMALS = np.random.default_rng(0).normal(size=(2000, 3))
NORMALS /= np.linalg.norm(NORMALS, axis=1, keepdims=True)


def _irradiance(directions: np.ndarray, power: np.ndarray) -> np.ndarray:
    """Σ power · max(0, n·d) at NORMALS, 100 normals at a time to bound memory."""
    return np.concatenate(
        [np.maximum(chunk @ directions.T, 0) @ power for chunk in np.array_split(NORMALS, 20)]
    )


def _unwrap(camera: FakeMirrorBallCamera, width: int, height: int):
    return _unwrap_with(camera, camera.truth.intrinsics, width, height)


def _unwrap_with(camera: FakeMirrorBallCamera, intrinsics: Intrinsics, width: int = 360, height: int = 180):
    t = camera.truth
    none = np.zeros(t.radiance.shape, bool)
    return UnwrapStage(t.ball, intrinsics, EnvmapSettings(width, height))(HdrImage(t.radiance, none, none, 0))


@pytest.fixture(
    scope="module",
    params=[(3, 0), (8, 0), (20, 0), (100, 0), (3, 15), (8, 15), (20, 15), (100, 15)],
    ids=lambda p: f"d/R={p[0]}-offset={p[1]}px",
)
def camera(request):
    d_over_r, offset = request.param
    return FakeMirrorBallCamera(
        width=400,
        height=400,
        radius_m=0.05,
        distance_m=0.05 * d_over_r,
        offset_px=(offset, -offset),
        env_height=256,
        supersample=3,
        sun=1e4,
    )


@pytest.fixture(scope="module")
def unwrapped(camera):
    return _unwrap(camera, 360, 180)


def test_the_sun_comes_back_within_a_tenth_of_a_degree(unwrapped):
    sky = FakeMirrorBallCamera(width=8, height=8, env_height=256, sun=0.0).truth.environment
    sky = sample_latlong(sky, latlong_directions(360, 180))
    assert sun_error_deg(unwrapped.radiance, sky, SUN_DIRECTION) <= 0.1


def test_irradiance_outside_the_blind_cone_is_within_one_percent(camera, unwrapped):
    assert _irradiance_error(camera, unwrapped) <= 0.01


def _irradiance_error(camera: FakeMirrorBallCamera, env) -> float:
    """nRMSE of the irradiance from the unwrapped map's valid texels against the true map's."""
    t = camera.truth
    dirs = latlong_directions(360, 180).reshape(-1, 3)
    solid = latlong_solid_angles(360, 180).reshape(-1)
    seen = env.valid.reshape(-1)
    estimate = _irradiance(dirs[seen], env.radiance.reshape(-1, 3)[seen] * solid[seen, None])
    height, width = t.environment.shape[:2]
    true_dirs = latlong_directions(width, height).reshape(-1, 3)
    true_solid = latlong_solid_angles(width, height).reshape(-1)
    outside = true_dirs @ t.ball.axis < np.cos(t.ball.blind_cone_half_angle_rad + np.radians(1.0))
    truth = _irradiance(true_dirs[outside], t.environment.reshape(-1, 3)[outside] * true_solid[outside, None])
    return float(np.sqrt(np.mean((estimate - truth) ** 2)) / np.sqrt(np.mean(truth**2)))


def test_opencv_intrinsics_unwrap_as_exactly_as_the_truth():
    """Intrinsics written the way OpenCV writes them (principal point at the centre of a 400² image:
    199.5, pixel centres at integers) give the same round trip as the fake's own truth; the
    half-pixel slip of the old +0.5 convention would cost a third of a degree of sun direction."""
    camera = FakeMirrorBallCamera(width=400, height=400, distance_m=0.05 * 20, env_height=256, supersample=3)
    t = camera.truth
    matrix = np.array([[t.intrinsics.fx, 0, 199.5], [0, t.intrinsics.fy, 199.5], [0, 0, 1]])
    # The ball's centre, in OpenCV's camera frame (+Y down, +Z ahead), projects where the fake drew it.
    centre_cv = np.asarray(t.ball.centre_m) * np.array([1.0, -1.0, -1.0])
    drawn, _ = cv2.projectPoints(centre_cv[None], np.zeros(3), np.zeros(3), matrix, np.zeros(5))
    np.testing.assert_allclose(drawn.reshape(2), t.intrinsics.project(np.asarray(t.ball.centre_m)), atol=1e-9)
    sky = FakeMirrorBallCamera(width=8, height=8, env_height=256, sun=0.0).truth.environment
    sky = sample_latlong(sky, latlong_directions(360, 180))
    errors = {}
    for name, cx in (("opencv", matrix[0, 2]), ("slipped", matrix[0, 2] + 0.5)):
        lens = Intrinsics(matrix[0, 0], matrix[1, 1], cx, cx, 400, 400)
        env = _unwrap_with(camera, lens)
        errors[name] = (_irradiance_error(camera, env), sun_error_deg(env.radiance, sky, SUN_DIRECTION))
    assert errors["opencv"][0] <= 0.003 and errors["opencv"][1] <= 0.05
    assert errors["slipped"][1] > 0.2
