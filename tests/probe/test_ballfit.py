"""The ball's outline against the fake's true silhouette, and on the real photos' crop boxes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.imageio import read_image, write_image
from station.core.mirrorball import BallGeometry
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.ballfit import find_ball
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
        assert outline.centre_px == pytest.approx((200.0, 200.0), abs=0.5)
        assert outline.radius_px == pytest.approx(true_radius, abs=0.5)
    else:
        assert 0.5 < outline.coverage < 0.8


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


def test_real_dome_mirror_is_found_at_its_lip(shared_data):
    # The store's mirror is a dome with a clear plastic lip: its sharpest circle is the lip's
    # outer edge, 5% outside the crop box that marks where the reflection ends. The fit is
    # concentric with the box; the radius needs --ball by hand for such a mirror.
    pixels = read_image(shared_data / "mirrorball" / "store.jpg")
    outline = find_ball(pixels)
    box = crop_boxes(shared_data / "mirrorball")["store.jpg"]
    assert outline.centre_px == pytest.approx(box.centre, abs=0.01 * box.half_size)
    assert 1.0 < outline.radius_px / box.half_size < 1.06


def test_station_ball_prints_and_writes_d_over_r(tmp_path):
    camera = _fake(20, 30.0)
    image = tmp_path / "probe.png"
    write_image(image, (camera.grab().pixels >> 2).astype(np.uint8))
    k = camera.truth.intrinsics
    out = tmp_path / "ball.json"
    result = run_station(
        ["ball", str(image), "--intrinsics", f"{k.fx},{k.fy},{k.cx},{k.cy}", "--out", str(out)]
    )
    assert result.returncode == 0, result.stderr
    assert "d/R = " in result.stdout
    data = json.loads(out.read_text())
    assert data["d_over_r"] == pytest.approx(20, rel=0.005) and data["coverage"] > 0.8
    flat = tmp_path / "flat.png"
    write_image(flat, np.full((64, 64, 3), 100, np.uint8))
    result = run_station(["ball", str(flat)])
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "outline" in result.stderr
