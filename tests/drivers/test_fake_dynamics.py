"""The fake camera's moving scene against its own ground truth over time (drivers/fake_dynamics.py)."""

import time

import numpy as np
import pytest

from station.core.envmap import direction_angles, directions_to_latlong, latlong_solid_angles
from station.core.errors import StationError
from station.core.mirrorball import reflect_view_rays
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_dynamics import render
from station.drivers.sources import open_camera

SMALL = {"width": 96, "height": 96, "env_height": 64, "supersample": 1}
EXACT = {**SMALL, "noise": False, "bits": 16, "latency": 0, "pace": False}


def _exposure(cam: FakeMirrorBallCamera, frame) -> np.ndarray:
    """The sensor exposure fraction decoded from a noise-free frame's codes."""
    return cam.truth.response.inverse(frame.pixels / frame.max_code)


def _codes(cam: FakeMirrorBallCamera, exposure_s: float, radiance: np.ndarray) -> np.ndarray:
    """The noise-free sensor model applied to ``radiance``."""
    x = np.clip(cam.gain * cam.truth.exposure_fraction(exposure_s, radiance), 0.0, 1.0)
    return np.rint(cam.truth.response.forward(x) * ((1 << cam.bits) - 1))


def test_a_still_fake_is_the_sensor_model_on_its_one_rendering_as_before():
    """Same seed, same codes: the noise is drawn in the same order from the same generator,
    on the same radiance, and the new options at their defaults change nothing."""
    options = {**SMALL, "env": "sky", "seed": 7}
    cam = FakeMirrorBallCamera(**options)
    explicit = FakeMirrorBallCamera(
        **options, fps=30.0, pace=None, lamp=False, sun_speed_deg_s=0.0, dim_per_s=0.0, flicker_hz=0.0
    )
    assert not cam.scene.moving
    rng = np.random.default_rng(7)
    t = cam.truth
    before = time.monotonic()
    for exposure_s in (1 / 60, 1 / 60, 1 / 500):  # latency 1: the second frame is the first at 1/500
        frame = cam.grab()
        np.testing.assert_array_equal(frame.pixels, explicit.grab().pixels)
        x = np.float32(frame.exposure_s) * ((t.sensitivity * t.balance.astype(np.float32)) * t.radiance)
        electrons = x * t.full_well
        noise = np.sqrt(np.maximum(electrons, 0.0)) * rng.standard_normal(x.shape, dtype=np.float32)
        noise += t.read_noise * rng.standard_normal(x.shape, dtype=np.float32)
        x = np.clip(cam.gain * ((electrons + noise) / t.full_well), 0.0, 1.0)
        np.testing.assert_array_equal(frame.pixels, np.rint(t.response.forward(x) * 1023).astype(np.uint16))
        assert before <= frame.timestamp_s <= time.monotonic()  # stamped on the wall clock, unpaced
        cam.set_exposure(exposure_s)
        explicit.set_exposure(exposure_s)
    rendered, _, _ = render(t.environment, t.intrinsics, t.ball, 1, 1.0)
    np.testing.assert_array_equal(t.radiance, rendered)
    assert cam.truth_radiance(0.3, 0.01) is cam.truth_radiance(5.0, 0.1)


def test_frames_are_the_sensor_model_on_truth_radiance_with_exact_scene_times():
    cam = FakeMirrorBallCamera(**EXACT, env="panels", fps=25.0, lamp=True, occluder_speed_px_s=300.0)
    exposure_s = cam.set_exposure(1 / 400)
    frames = [cam.grab() for _ in range(4)]
    for k, frame in enumerate(frames):
        assert frame.sequence == k + 1
        assert cam.frame_time(k) == k / 25.0
        assert frame.timestamp_s - frames[0].timestamp_s == pytest.approx(k / 25.0, abs=1e-9)
        expected = _codes(cam, exposure_s, cam.truth_radiance(k / 25.0, exposure_s))
        np.testing.assert_array_equal(frame.pixels, expected)
    np.testing.assert_array_equal(cam.expose(exposure_s, 2 / 25.0), frames[2].pixels)


def test_a_frame_exposed_across_a_toggle_lies_between_off_and_on_in_proportion():
    """fps 500, 1 ms exposures: frame 3 covers [6, 7] ms and the lamp switches on at 6.25 ms."""
    cam = FakeMirrorBallCamera(**EXACT, env="panels", fps=500.0, step_at_s=0.00625)
    assert cam.step_times(1.0) == [0.00625]
    assert not cam.lamp_on(0.006) and cam.lamp_on(0.00625)
    exposure_s = cam.set_exposure(1e-3)
    x = [_exposure(cam, cam.grab()) for _ in range(6)]
    lit = (x[4] - x[2]) > 0.05
    assert lit.sum() > 20
    np.testing.assert_allclose((x[3] - x[2])[lit] / (x[4] - x[2])[lit], 0.75, atol=2e-3)
    np.testing.assert_array_equal(x[0], x[2])
    np.testing.assert_array_equal(x[4], x[5])
    off, on = (cam.truth_environment(t) for t in (0.006, 0.0063))
    assert on.max() > 100 > off.max()
    layers = dict(zip(("base", "lamp"), cam.truth_layers(0.0063), strict=True))
    np.testing.assert_allclose(
        cam.truth_radiance(0.006, exposure_s),
        cam.scene.radiance_at(0.0) + 0.75 * (cam.scene.radiance_at(0.007) - cam.scene.radiance_at(0.0)),
        rtol=1e-5,
        atol=1e-5,
    )
    assert layers["lamp"][0] == 1.0


def test_periodic_steps_and_the_exact_lamp_integral():
    cam = FakeMirrorBallCamera(**SMALL, lamp=True, step_at_s=0.5, step_period_s=0.25, flicker_hz=100.0)
    assert cam.step_times(1.3) == [0.5, 0.75, 1.0, 1.25]
    assert [cam.lamp_on(t) for t in (0.4, 0.5, 0.7, 0.8, 1.1, 1.3)] == [True, False, False, True, False, True]
    time_model = cam.scene.time
    for start_s, exposure_s in [(0.45, 0.1), (0.6, 0.5), (0.1234, 0.0007), (0.7, 0.03)]:
        t = np.linspace(start_s, start_s + exposure_s, 400001)
        on = np.array([time_model.lamp_on(v) for v in t[::1000]])
        weight = np.repeat(on, 1000)[: len(t)] * (1 + 0.3 * np.sin(2 * np.pi * 100 * t))
        numeric = np.trapezoid(weight, t) / exposure_s
        assert time_model.lamp_mean(start_s, exposure_s) == pytest.approx(numeric, abs=3e-3)


def test_the_sun_moves_in_the_image_at_the_stated_rate():
    speed = 20.0  # degrees per second: frame 1, at t = 1 s, shows the sun 20° further round
    cam = FakeMirrorBallCamera(
        **{**EXACT, "width": 160, "height": 160, "env_height": 128, "supersample": 2},
        fps=1.0,
        sun_speed_deg_s=speed,
    )
    exposure_s = cam.set_exposure(1 / 4000)
    t = cam.truth
    azimuths = []
    for k in range(2):
        x = _exposure(cam, cam.grab())[..., 1]
        assert x.max() < 0.99  # the sun is not clipped
        bright = x > 0.2 * x.max()
        rows, columns = np.nonzero(bright)
        w = x[bright]
        cx, cy = (columns * w).sum() / w.sum(), (rows * w).sum() / w.sum()
        k_ = t.intrinsics
        ray = np.array([(cx - k_.cx) / k_.fx, -(cy - k_.cy) / k_.fy, -1.0])
        direction, hit = reflect_view_rays(ray / np.linalg.norm(ray), t.ball)
        assert hit
        azimuths.append(np.degrees(direction_angles(direction)[0]))
        # the truth agrees: the map's brightest texel is where sun_direction says
        env = cam.truth_environment(k + exposure_s / 2)
        expected = directions_to_latlong(cam.scene.time.sun_direction(k + exposure_s / 2), 256, 128)
        peak = np.unravel_index(np.argmax(env[..., 0]), env.shape[:2])
        assert peak == pytest.approx((expected[1], expected[0]), abs=1.0)
    moved = (azimuths[1] - azimuths[0] + 180) % 360 - 180
    assert moved == pytest.approx(-speed, abs=1.0)  # right-handed about +Y: the azimuth falls


def test_the_moving_suns_image_is_the_rendering_of_the_true_environment():
    cam = FakeMirrorBallCamera(**{**SMALL, "supersample": 2}, sun_speed_deg_s=30.0, lamp=True)
    t = cam.truth
    for t_s in (0.0, 1.7, 4.2):
        rendered, _, _ = render(cam.truth_environment(t_s), t.intrinsics, t.ball, 2, 1.0)
        np.testing.assert_allclose(cam.scene.radiance_at(t_s), rendered, rtol=1e-4, atol=1e-4)


def test_dimming_follows_its_law():
    cam = FakeMirrorBallCamera(**EXACT, env="panels", fps=1.0, dim_per_s=0.4, lamp=True)
    exposure_s = cam.set_exposure(1e-3)
    x = [_exposure(cam, cam.grab()) for _ in range(3)]
    use = (x[0] > 0.01) & (x[0] < 0.9)
    for k in (1, 2):
        np.testing.assert_allclose((x[k] / x[0])[use], 0.6**k, rtol=2e-3)
    np.testing.assert_allclose(cam.truth_environment(2.5), 0.6**2.5 * cam.truth_environment(0.0), rtol=1e-5)
    later, first = (cam.truth_radiance(t_s, exposure_s).mean() for t_s in (1.0, 0.0))
    assert later == pytest.approx(0.6 * first, rel=1e-5)


def test_the_occluder_moves_between_frames_blurs_exactly_and_is_not_in_the_environment():
    speed, width = 960.0, 20.0  # 32 px a frame at 30 fps, wrapping round the 96-px image
    cam = FakeMirrorBallCamera(**EXACT, env="sky", occluder_speed_px_s=speed, occluder_width_px=width)
    plain = FakeMirrorBallCamera(**EXACT, env="sky")
    for start_s, exposure_s in [(0.0, 1e-3), (0.05, 0.01), (0.11, 1 / 30), (0.3, 1e-6), (0.2, 0.5)]:
        cover = cam.occluder_coverage(start_s, exposure_s)
        assert cover.shape == (96, 96) and cover.min() >= 0 and cover.max() <= 1
        assert cover[0].sum() == pytest.approx(width, abs=1e-6)  # the bar's whole width, wrapped or not
        # against brute force: the instantaneous coverage averaged over many instants
        columns = np.arange(96) - 0.5
        instants = start_s + exposure_s * (np.arange(4000) + 0.5) / 4000
        left = (-0.5 + speed * instants[:, None]) % 96
        overlap = sum(
            np.clip(np.minimum(left + width + m, columns + 1) - np.maximum(left + m, columns), 0, None)
            for m in (-96, 0, 96)
        )
        np.testing.assert_allclose(cover[0], overlap.mean(axis=0), atol=2e-3)
    exposure_s = cam.set_exposure(1 / 1000)
    plain.set_exposure(exposure_s)
    frames = [cam.grab().pixels[..., 1].astype(float) for _ in range(2)]
    clear = plain.grab().pixels[..., 1].astype(float)
    dark = [np.flatnonzero((f < clear).mean(axis=0) > 0.5) for f in frames]
    centre = 0.5 * (width - 1) + 0.5 * speed * exposure_s  # at mid-exposure of frame 0
    assert np.median(dark[0]) == pytest.approx(centre, abs=1.0)
    assert np.median(dark[1]) == pytest.approx(centre + speed / 30, abs=1.0)
    np.testing.assert_array_equal(cam.truth_environment(0.01), plain.truth_environment(0.01))
    bracket = cam.capture_bracket((1 / 4000, 1 / 1000))  # the bar moves between a bracket's frames
    starts = [(f.sequence - 1) / 30 for f in bracket.frames]
    assert starts[1] > starts[0]
    assert not np.array_equal(*(cam.occluder_coverage(t_s, 1e-3) for t_s in starts))
    full = cam.occluder_coverage(1 / 30, exposure_s) == 1
    np.testing.assert_allclose(cam.truth_radiance(1 / 30, exposure_s)[full], 0.02, rtol=1e-6)


def test_flicker_vanishes_over_whole_periods_and_spreads_short_exposures_as_integrated():
    options = {**EXACT, "env": "panels", "lamp": True, "flicker_hz": 100.0, "flicker_depth": 0.5}
    cam = FakeMirrorBallCamera(**options)
    steady = FakeMirrorBallCamera(**{**options, "flicker_hz": 0.0})
    for exposure_s in (0.01, 0.02):
        cam.set_exposure(exposure_s)
        frames = [cam.grab().pixels for _ in range(4)]
        for frame in frames[1:]:
            assert np.abs(frame.astype(int) - frames[0]).max() <= 1
    lit = cam.scene.radiance_at(0.0)[..., 1] > 80  # the lamp (117 in green), not the panels (≤ 54)
    short_s = cam.set_exposure(1e-4)
    steady.set_exposure(short_s)
    steady_x = _exposure(steady, steady.grab())
    ratios, predicted = [], []
    for _ in range(6):
        frame = cam.grab()
        start_s = (frame.sequence - 1) / 30.0
        ratios.append(np.median((_exposure(cam, frame) / steady_x)[..., 1][lit]))
        omega = 2 * np.pi * 100.0
        swing = np.cos(omega * start_s) - np.cos(omega * (start_s + short_s))
        predicted.append(1 + 0.5 * swing / (omega * short_s))
    np.testing.assert_allclose(ratios, predicted, atol=0.01)
    assert np.ptp(ratios) == pytest.approx(0.5 * np.sqrt(3), abs=0.02)  # phases 0, ±120°: ±sin 60°·depth
    np.testing.assert_array_equal(cam.truth_environment(0.0123), steady.truth_environment(0.0123))


def test_truth_layers_sum_to_the_environment_and_keep_their_identity():
    cam = FakeMirrorBallCamera(
        **SMALL, lamp=True, step_at_s=0.2, sun_speed_deg_s=10.0, dim_per_s=0.1, occluder_speed_px_s=50.0
    )
    for height in (None, 32, 128):
        first, later = cam.truth_layers(0.1, height), cam.truth_layers(0.9, height)
        assert len(first) == 3
        assert first[0][1] is later[0][1] and first[1][1] is later[1][1]  # base and lamp: cached
        assert first[2][1] is not later[2][1]  # the moving sun
        assert (first[1][0], later[1][0]) == (pytest.approx(0.9**0.1), 0.0)  # the lamp went off at 0.2 s
        for t_s, layers in ((0.1, first), (0.9, later)):
            env = cam.truth_environment(t_s, height)
            assert env.shape == ((height or 64), 2 * (height or 64), 3) and env.dtype == np.float32
            weighted = sum(w * layer.astype(np.float64) for w, layer in layers)
            np.testing.assert_allclose(env, weighted, rtol=1e-5)
    power = {
        h: (cam.truth_environment(0.1, h) * latlong_solid_angles(2 * h, h)[..., None]).sum(axis=(0, 1))
        for h in (64, 32, 128)
    }
    np.testing.assert_allclose(power[32], power[64], rtol=0.02)
    np.testing.assert_allclose(power[128], power[64], rtol=0.02)


def test_a_paced_camera_keeps_real_time_and_drops_the_frames_a_late_consumer_missed():
    cam = FakeMirrorBallCamera(**{**SMALL, "noise": False, "latency": 0}, fps=50.0, occluder_speed_px_s=100.0)
    exposure_s = cam.set_exposure(1e-3)
    start = time.monotonic()
    frames = [cam.grab() for _ in range(3)]
    assert time.monotonic() - start >= 2 / 50 + exposure_s - 1e-3
    assert [f.sequence for f in frames] == [1, 2, 3]
    assert frames[0].timestamp_s <= start + 0.01
    time.sleep(0.1)
    late = cam.grab()
    assert late.sequence >= 3 + 5
    assert late.timestamp_s - frames[0].timestamp_s == pytest.approx((late.sequence - 1) / 50, abs=1e-9)
    assert late.timestamp_s <= time.monotonic()


def test_the_options_come_typed_from_the_uri():
    cam = open_camera(
        "fake://mirrorball?width=32&height=32&env_height=16&supersample=1&lamp=1&step_at_s=0.5"
        "&step_period_s=0.25&pace=0&flicker_hz=120&flicker_depth=0.2&occluder_speed_px_s=-40&occluder_width_px=8"
    )
    assert isinstance(cam, FakeMirrorBallCamera)
    options = (cam.pace, cam.step_period_s, cam.flicker_hz, cam.occluder_speed_px_s)
    assert options == (False, 0.25, 120.0, -40.0)
    assert cam.scene.moving


@pytest.mark.parametrize(
    "options",
    [
        {"fps": 0.0},
        {"fps": float("nan")},
        {"step_at_s": -1.0},
        {"step_period_s": 0.5},
        {"step_at_s": 0.1, "step_period_s": 1e-4},
        {"dim_per_s": 1.0},
        {"dim_per_s": -0.1},
        {"sun_speed_deg_s": float("inf")},
        {"sun_speed_deg_s": 5.0, "env": "panels"},
        {"occluder_speed_px_s": float("nan")},
        {"occluder_speed_px_s": 10.0, "occluder_width_px": 0.0},
        {"occluder_speed_px_s": 10.0, "occluder_width_px": 500.0},
        {"occluder_radiance": -1.0},
        {"flicker_hz": 100.0},
        {"lamp": True, "flicker_hz": -1.0},
        {"lamp": True, "flicker_hz": 100.0, "flicker_depth": 1.5},
        {"lamp": True, "lamp_radiance": 0.0},
    ],
)
def test_bad_dynamics_are_refused_in_one_sentence(options):
    with pytest.raises(StationError) as error:
        FakeMirrorBallCamera(**{**SMALL, **options})
    message = str(error.value)
    assert any(key in message for key in options) and "\n" not in message and ". " not in message
