"""The ball's outline against the fake's true silhouette, and on the real photos' crop boxes."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.imageio import read_image, write_image
from station.core.mirrorball import BallGeometry
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.ballfit import find_ball, radius_prior_px
from station.probe.overlay import draw_outline
from station.report.accuracy import crop_boxes
from tests.conftest import run_station

CHROME = 0.6
"""A real chrome ball's reflectance; at 1 the rim is only a kink in the image."""


def _fake(d_over_r: float, offset_px: float = 0.0, **kwargs) -> FakeMirrorBallCamera:
    return FakeMirrorBallCamera(
        width=400,
        height=400,
        distance_m=0.05 * d_over_r,
        reflectance=CHROME,
        offset_px=(offset_px, -offset_px / 2),
        latency=0,
        **kwargs,
    )


def _axis_error_deg(found: BallGeometry, truth: BallGeometry) -> float:
    return float(np.degrees(np.arccos(np.clip(found.axis @ truth.axis, -1.0, 1.0))))


@pytest.mark.parametrize("d_over_r", [3, 8, 20, 100])
@pytest.mark.parametrize("offset_px", [0.0, 60.0])
def test_outline_gives_the_true_ball_on_and_off_axis(d_over_r, offset_px):
    # Off axis by 60 px the 180-px ball runs off the frame: about a third of its rim is missing.
    camera = _fake(d_over_r, offset_px)
    truth = camera.truth
    outline = find_ball(camera.grab().pixels, max_code=1023)
    ball = outline.geometry(truth.intrinsics, radius_m=truth.ball.radius_m)
    assert _axis_error_deg(ball, truth.ball) < 0.05
    assert ball.distance_m / ball.radius_m == pytest.approx(d_over_r, rel=0.005)
    if offset_px == 0:
        true_radius = truth.intrinsics.fx * np.tan(truth.ball.blind_cone_half_angle_rad)
        # The sky's gradient next to the rim shifts the steepest step by up to 0.4 px here
        # (on a uniform environment the error is under 0.01 px).
        # OpenCV's convention: the centre of the 400² image is (199.5, 199.5).
        assert outline.centre_px == pytest.approx((199.5, 199.5), abs=0.5)
        assert outline.confident and not outline.warnings
        assert outline.radius_px == pytest.approx(true_radius, abs=0.5)
    else:
        assert 0.5 < outline.coverage < 0.8


def _fits(outline, truth) -> bool:
    """Centre within 1 px and radius within 0.3% of the fake's true silhouette (on axis)."""
    true_radius = truth.intrinsics.fx * np.tan(truth.ball.blind_cone_half_angle_rad)
    apart = np.hypot(outline.centre_px[0] - truth.intrinsics.cx, outline.centre_px[1] - truth.intrinsics.cy)
    return bool(apart < 1.0 and abs(outline.radius_px / true_radius - 1) < 0.003)


# A dark ring just behind the ball (degrees from the camera's axis), which the ball reflects
# 2–30 px inside its 180-px rim; at reflectance 1 the rim has no step at all (the background
# matches it), at 0.8 a small one.
DECOYS = [
    (8, 0.6, "band:32,57"),
    (3, 0.6, "band:50,80"),
    (20, 0.6, "band:30,55"),
    (8, 0.6, "band:27,52"),
    (8, 0.8, "band:32,57"),
    (8, 1.0, "band:32,57"),
    (100, 1.0, "band:20,45"),
]


@pytest.mark.parametrize(("d_over_r", "reflectance", "env"), DECOYS)
def test_a_ring_reflected_inside_the_rim_is_never_a_confident_wrong_fit(d_over_r, reflectance, env):
    camera = FakeMirrorBallCamera(
        width=400, height=400, distance_m=0.05 * d_over_r, reflectance=reflectance, env=env, latency=0
    )
    outline = find_ball(camera.grab().pixels, max_code=1023)
    assert _fits(outline, camera.truth) or (not outline.confident and "low confidence" in outline.warnings[0])
    if reflectance == 0.6 and env != "band:27,52":
        # The rim steps 5 px or more outside the ring: the outermost consistent outline is the rim.
        assert _fits(outline, camera.truth)


def test_a_radius_prior_from_the_ball_size_and_lens_holds_or_refuses():
    camera = _fake(8)
    truth = camera.truth
    prior = radius_prior_px(truth.intrinsics, truth.ball.radius_m, truth.ball.distance_m)
    true_radius = truth.intrinsics.fx * np.tan(truth.ball.blind_cone_half_angle_rad)
    assert prior[0] < true_radius < prior[1] and prior[1] / prior[0] == pytest.approx(1.05 / 0.95)
    pixels = camera.grab().pixels
    outline = find_ball(pixels, max_code=1023, radius_px=prior)
    assert _fits(outline, truth) and outline.confident
    with pytest.raises(StationError, match="radius of 90–100 px"):
        find_ball(pixels, max_code=1023, radius_px=(90.0, 100.0))
    with pytest.raises(StationError, match=r"radius 0\.5 m at 0\.2 m"):
        radius_prior_px(truth.intrinsics, 0.5, 0.2)


def test_overlay_draws_the_outline_in_the_colour_of_its_confidence():
    camera = _fake(8)
    pixels = camera.grab().pixels
    outline = find_ball(pixels, max_code=1023)
    canvas = draw_outline(pixels, outline)
    assert canvas.shape == pixels.shape and canvas.dtype == np.uint8
    (cx, cy), r = outline.centre_px, outline.radius_px
    on_rim = canvas[round(cy), round(cx + r) - 1 : round(cx + r) + 2]
    assert np.any((on_rim[:, 1] > 200) & (on_rim[:, 0] < 50))  # green: confident
    doubtful = draw_outline(camera.truth.radiance, replace(outline, confident=False))  # HDR radiance too
    assert np.any(doubtful[round(cy), round(cx + r) - 1 : round(cx + r) + 2, 0] > 200)  # red


def test_outline_from_hdr_radiance_and_with_a_clipped_rim():
    camera = _fake(8)
    truth = camera.truth
    hdr = find_ball(truth.radiance).geometry(truth.intrinsics, truth.ball.radius_m)
    assert _axis_error_deg(hdr, truth.ball) < 0.05
    # Twenty times too long an exposure clips the sky and much of the rim.
    codes = camera.expose(20 / 30)
    clipped = np.any(codes >= 1023, axis=2)
    assert clipped.mean() > 0.2
    ldr = find_ball(codes, max_code=1023).geometry(truth.intrinsics, truth.ball.radius_m)
    assert _axis_error_deg(ldr, truth.ball) < 0.1
    assert ldr.distance_m / ldr.radius_m == pytest.approx(8, rel=0.01)


def test_silhouette_cone_round_trip_is_exact_off_axis():
    intrinsics = Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    ball = BallGeometry((0.4, -0.25, -1.5), 0.1)
    found = BallGeometry.from_silhouette(ball.outline_px(intrinsics), intrinsics, radius_m=0.1)
    assert found.centre_m == pytest.approx(ball.centre_m, abs=1e-9)


def test_no_ball_is_one_clear_error():
    with pytest.raises(StationError, match="could not find a mirror ball"):
        find_ball(np.full((64, 64, 3), 100, np.uint8))
    with pytest.raises(StationError, match="NaN or inf"):
        find_ball(np.full((64, 64, 3), np.nan, np.float32))


def test_real_ball_lies_in_its_crop_box(shared_data):
    pixels = read_image(shared_data / "mirrorball" / "lamp.jpg")
    outline = find_ball(pixels)
    box = crop_boxes(shared_data / "mirrorball")["lamp.jpg"]
    x, y, r = *outline.centre_px, outline.radius_px
    # Inside the box to within 2 px, and touching it within 0.3% on three sides (a cap hides
    # the lamp's bottom, where the box is looser).
    assert x - r > box.left - 2 and x + r < box.right + 2
    assert y - r > box.top - 2 and y + r < box.bottom + 2
    assert r > 0.997 * box.half_size and outline.rms_px < 1.0
    # Against the box: left +3.2, right −7.9, top +0.4, bottom −13.8 px (the cap); r = 0.9971 × half.
    assert outline.confident and not outline.warnings


def test_real_dome_mirror_is_found_at_its_lip(shared_data):
    # The store's mirror is a dome with a clear plastic lip: its sharpest circle is the lip's
    # outer edge, 5% outside the crop box that marks where the reflection ends. The fit is
    # concentric with the box; the radius needs --ball by hand for such a mirror.
    pixels = read_image(shared_data / "mirrorball" / "store.jpg")
    outline = find_ball(pixels)
    box = crop_boxes(shared_data / "mirrorball")["store.jpg"]
    assert outline.centre_px == pytest.approx(box.centre, abs=0.01 * box.half_size)
    assert 1.0 < outline.radius_px / box.half_size < 1.06
    # The lip's inner edge is a concentric rival, so the fit says it is not sure.
    assert not outline.confident and "low confidence" in outline.warnings[0]


def test_station_ball_prints_and_writes_d_over_r(tmp_path):
    camera = _fake(20, 30.0)
    image = tmp_path / "probe.png"
    write_image(image, (camera.grab().pixels >> 2).astype(np.uint8))
    k = camera.truth.intrinsics
    out = tmp_path / "ball.json"
    lens = [
        "--intrinsics",
        f"{k.fx},{k.fy},{k.cx},{k.cy}",
        "--size",
        f"{camera.radius_m},{camera.distance_m}",
    ]
    result = run_station(
        ["ball", "--image", str(image), *lens, "--out", str(out), "--overlay", str(tmp_path / "o.png")]
    )
    assert result.returncode == 0, result.stderr
    assert "d/R = " in result.stdout
    data = json.loads(out.read_text())
    assert data["d_over_r"] == pytest.approx(20, rel=0.005) and data["coverage"] > 0.8
    assert data["confident"] and data["pixel_convention"] == "opencv"
    assert read_image(tmp_path / "o.png").shape == (400, 400, 3)
    flat = tmp_path / "flat.png"
    write_image(flat, np.full((64, 64, 3), 100, np.uint8))
    result = run_station(["ball", "--image", str(flat)])
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "outline" in result.stderr
