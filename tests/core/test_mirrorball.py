"""Exact mirror-ball geometry: the law of reflection, the inverse map and the blind cone."""

import json

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry, ball_points_for_directions, reflect_view_rays


def _setup(d_over_r: float):
    radius = 0.05
    focal = 0.45 * 200 / np.tan(np.arcsin(1 / d_over_r))
    k = Intrinsics(focal, focal, 100.0, 100.0, 200, 200)
    ball = BallGeometry((0.1 * radius, -0.05 * radius, -radius * d_over_r), radius)
    return k, ball


@pytest.mark.parametrize("d_over_r", [1.5, 8.0, 1000.0])
def test_reflection_obeys_the_law_of_reflection(d_over_r):
    k, ball = _setup(d_over_r)
    rays = k.view_rays()
    reflected, hit = reflect_view_rays(rays, ball)
    assert hit.sum() > 1000
    r, d = rays[hit], reflected[hit]
    b = r @ np.asarray(ball.centre_m)
    t = b - np.sqrt(b * b - (np.sum(np.square(ball.centre_m)) - ball.radius_m**2))
    n = (r * t[:, None] - ball.centre_m) / ball.radius_m
    np.testing.assert_allclose(np.sum(-r * n, axis=1), np.sum(d * n, axis=1), atol=1e-9)  # equal angles
    np.testing.assert_allclose(np.einsum("ij,ij->i", np.cross(-r, n), d), 0.0, atol=1e-9)  # coplanar


@pytest.mark.parametrize("d_over_r", [1.5, 8.0, 1000.0])
def test_inverse_map_finds_the_pixel_again(d_over_r):
    k, ball = _setup(d_over_r)
    reflected, hit = reflect_view_rays(k.view_rays(), ball)
    points, visible = ball_points_for_directions(reflected[hit], ball)
    assert visible.all()
    jj, ii = np.nonzero(hit)
    pixels = k.project(points)
    np.testing.assert_allclose(pixels[:, 0], ii, atol=1e-4)  # pixel centres at integers (OpenCV)
    np.testing.assert_allclose(pixels[:, 1], jj, atol=1e-4)


def test_blind_cone_is_behind_the_ball():
    _, ball = _setup(8.0)
    half = ball.blind_cone_half_angle_rad
    assert half == pytest.approx(np.arcsin(ball.radius_m / ball.distance_m))
    axis = ball.axis
    helper = np.cross(axis, [0.0, 1.0, 0.0])
    helper /= np.linalg.norm(helper)
    inside = np.cos(0.9 * half) * axis + np.sin(0.9 * half) * helper
    outside = np.cos(1.1 * half) * axis + np.sin(1.1 * half) * helper
    _, visible = ball_points_for_directions(np.array([inside, outside, -axis]), ball)
    assert visible.tolist() == [False, True, True]


def test_orthographic_formula_would_be_wrong_by_about_the_cone_angle():
    """At d/R = 8 the finite-distance model differs from the orthographic one by up to ~asin(R/d)."""
    k, ball = _setup(8.0)
    rays = k.view_rays()
    exact, hit = reflect_view_rays(rays, ball)
    # orthographic: every ray parallel to the axis
    parallel = np.broadcast_to(ball.axis, rays.shape)
    b = rays @ np.asarray(ball.centre_m)
    t = b - np.sqrt(np.maximum(b * b - (np.sum(np.square(ball.centre_m)) - ball.radius_m**2), 0))
    n = (rays * t[..., None] - ball.centre_m) / ball.radius_m
    ortho = parallel - 2 * np.sum(parallel * n, axis=-1, keepdims=True) * n
    error = np.degrees(np.arccos(np.clip(np.sum(exact * ortho, axis=-1), -1, 1)))[hit]
    assert (
        0.8 * np.degrees(ball.blind_cone_half_angle_rad)
        < error.max()
        < 1.2 * np.degrees(ball.blind_cone_half_angle_rad)
    )


@pytest.mark.parametrize(
    "centre, radius",
    [
        ((0, 0, -0.5), 0.0),
        ((0, 0, -0.04), 0.05),
        ((0, 0, 0.5), 0.05),
        ((0, 0, -1), np.nan),
        ((np.nan, 0, -1), 0.05),
        ((np.inf, 0, -1), 0.05),
    ],
)
def test_impossible_balls_are_refused(centre, radius):
    with pytest.raises(StationError):
        BallGeometry(centre, radius)


IMAGE = Intrinsics(500.0, 500.0, 99.5, 79.5, 200, 160)


@pytest.mark.parametrize(
    "circle, message",
    [
        ((99.5, 79.5, 0.0), "radius 0 px must be positive"),
        ((99.5, 79.5, np.nan), "must be positive and finite"),
        ((np.nan, 79.5, 40.0), "centre .* must be finite"),
        ((500.0, 500.0, 40.0), r"centre \(500, 500\) px lies outside the 200×160 image"),
        ((-1.0, 79.5, 40.0), "lies outside"),
        ((99.5, 79.5, 129.0), "radius 129 px is larger than the 200×160 image"),
    ],
)
def test_a_ball_outline_the_image_cannot_show_is_refused(circle, message):
    with pytest.raises(StationError, match=message):
        BallGeometry.from_image_circle(*circle, IMAGE)


@pytest.mark.parametrize(
    "circle",
    [(190.0, 79.5, 60.0), (99.5, 79.5, 100.5)],
    ids=["cut by the frame", "a probe cropped to the ball, its fit a fraction over the side"],
)
def test_a_ball_cut_by_the_frame_is_still_a_ball(circle):
    ball = BallGeometry.from_image_circle(*circle, IMAGE, radius_m=0.05)
    assert ball.distance_m > ball.radius_m


@pytest.mark.parametrize(
    "ball, message",
    [
        (BallGeometry((3.0, 0.0, -0.5), 0.05), "lies outside the 200×160 image"),  # far off to the side
        (BallGeometry((0.0, 0.0, -0.06), 0.05), "larger than the 200×160 image"),  # filling the view
    ],
)
def test_a_calibration_whose_ball_its_lens_cannot_see_is_refused(ball, message, tmp_path):
    from station.core.calibration import Calibration, InverseResponse

    with pytest.raises(StationError, match=message):
        Calibration(InverseResponse.linear(8), ball=ball, intrinsics=IMAGE)
    good = Calibration(InverseResponse.linear(8), ball=BallGeometry((0.0, 0.0, -0.5), 0.05), intrinsics=IMAGE)
    good.save(tmp_path / "calib.json")
    data = json.loads((tmp_path / "calib.json").read_text())
    data["ball"] = ball.to_dict()
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(StationError, match=f"calibration file {tmp_path / 'bad.json'}: .*{message}"):
        Calibration.load(tmp_path / "bad.json")
