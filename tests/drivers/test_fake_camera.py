"""The fake mirror-ball camera against its own ground truth and its stated sensor model."""

import numpy as np
import pytest

from station.core.envmap import sample_latlong
from station.core.errors import StaleFrameError, StationError
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_sensor import FilmicResponse

SMALL = {"width": 96, "height": 96, "env_height": 64, "supersample": 1}


def test_response_curves_are_monotonic_distinct_and_invertible():
    response = FilmicResponse()
    x = np.repeat(np.linspace(0, 1, 1001)[:, None], 3, axis=1)
    y = response.forward(x.astype(np.float32)).astype(np.float64)
    assert np.all(np.diff(y, axis=0) >= 0)
    np.testing.assert_allclose(y[0], 0.0, atol=1e-7)
    np.testing.assert_allclose(y[-1], 1.0, atol=1e-6)
    assert np.ptp(y[500]) > 0.02  # channels differ
    np.testing.assert_allclose(response.inverse(y), x, atol=1e-5)


def test_a_centred_ball_is_drawn_symmetric_about_the_opencv_image_centre():
    """Pixel (i, j) is centred at (i, j), so the principal point of a centred lens is ((w − 1)/2,
    (h − 1)/2) and a ball on the axis covers pixels i and w − 1 − i alike; its outline, projected
    with the truth, passes where the mask ends."""
    cam = FakeMirrorBallCamera(**{**SMALL, "width": 96, "height": 80})
    k, mask = cam.truth.intrinsics, cam.truth.ball_mask
    assert (k.cx, k.cy) == (47.5, 39.5)
    np.testing.assert_array_equal(mask, mask[::-1, ::-1])
    radius = np.hypot(*(cam.truth.ball.outline_px(k) - (k.cx, k.cy)).T).mean()
    columns = np.flatnonzero(mask[40])
    assert columns[0] - 0.5 <= k.cx - radius <= columns[0] + 0.5
    assert columns[-1] - 0.5 <= k.cx + radius <= columns[-1] + 0.5


def test_a_pedestal_lifts_black_and_still_inverts():
    response = FilmicResponse(pedestal=16 / 255)
    x = np.repeat(np.linspace(0, 1, 101)[:, None], 3, axis=1)
    y = response.forward(x.astype(np.float32)).astype(np.float64)
    np.testing.assert_allclose(y[0], 16 / 255, atol=1e-7)
    np.testing.assert_allclose(y[-1], 1.0, atol=1e-6)
    np.testing.assert_allclose(response.inverse(y), x, atol=1e-5)
    assert np.all(response.inverse(np.full(3, 10 / 255)) == 0)  # under the pedestal: no exposure


def test_truth_radiance_is_the_environment_along_the_exact_reflection():
    cam = FakeMirrorBallCamera(**SMALL, env="rainbow")
    t = cam.truth
    rays = t.intrinsics.view_rays()
    centre = np.asarray(t.ball.centre_m)
    for row, col in [(48, 48), (30, 60), (70, 25)]:
        r = rays[row, col]
        b = r @ centre
        distance = b - np.sqrt(b * b - (centre @ centre - t.ball.radius_m**2))
        n = (r * distance - centre) / t.ball.radius_m
        reflected = r - 2 * (r @ n) * n
        np.testing.assert_allclose(t.radiance[row, col], sample_latlong(t.environment, reflected), rtol=1e-5)
        assert t.ball_mask[row, col]
    # A corner pixel misses the ball and sees the environment along its own ray.
    assert not t.ball_mask[0, 0]
    np.testing.assert_allclose(t.radiance[0, 0], sample_latlong(t.environment, rays[0, 0]), rtol=1e-5)


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_noise_free_code_brackets_the_true_exposure(bits):
    """code = response(exposure × radiance), to within half a code step."""
    cam = FakeMirrorBallCamera(**SMALL, bits=bits, noise=False)
    t = cam.truth
    exposure_s = cam.set_exposure(1 / 500)
    frame = cam.grab()
    for _ in range(cam.exposure_latency):
        frame = cam.grab()
    assert frame.exposure_s == exposure_s
    assert frame.pixels.dtype == (np.uint8 if bits == 8 else np.uint16)
    max_code = (1 << bits) - 1
    assert frame.pixels.max() <= max_code
    x = t.exposure_fraction(exposure_s).astype(np.float64)
    unsaturated = x < 0.999
    lo = t.response.inverse(np.clip((frame.pixels - 0.5) / max_code, 0, 1))
    hi = t.response.inverse(np.clip((frame.pixels + 0.5) / max_code, 0, 1))
    slack = 1e-6
    assert np.all((x >= lo - slack) & (x <= hi + slack) | ~unsaturated)


def test_saturation_clips_at_the_full_well():
    cam = FakeMirrorBallCamera(**SMALL, noise=False, bits=10, env="sky", sun=1e5)
    t = cam.truth
    exposure_s = cam.set_exposure(1 / 30)
    frame = [cam.grab() for _ in range(cam.exposure_latency + 1)][-1]
    x = t.exposure_fraction(exposure_s)
    assert (x >= 1).any() and (x < 1).any()
    assert np.all(frame.pixels[x >= 1] == 1023)
    assert np.all(frame.pixels[x < 0.99] < 1023)


def test_noise_matches_the_stated_shot_and_read_model():
    cam = FakeMirrorBallCamera(**SMALL, bits=16, noise=True, env="sky", seed=3)
    t = cam.truth
    exposure_s = cam.set_exposure(1 / 60)
    frame = [cam.grab() for _ in range(cam.exposure_latency + 1)][-1]
    x = t.exposure_fraction(exposure_s).astype(np.float64)
    measured = t.response.inverse(frame.pixels / 65535.0)
    use = (x > 0.01) & (x < 0.8)
    electrons = x * t.full_well
    sigma = np.sqrt(electrons + t.read_noise**2) / t.full_well
    z = (measured - x)[use] / sigma[use]
    assert use.sum() > 5000
    assert abs(z.mean()) < 0.05
    assert 0.9 < z.std() < 1.1


def test_exposure_is_clamped_rounded_and_reported():
    cam = FakeMirrorBallCamera(**SMALL)
    assert cam.set_exposure(10.0) == 1.0
    assert cam.set_exposure(1e-9) == pytest.approx(1e-6)
    assert cam.set_exposure(1 / 3) == pytest.approx(0.333333)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(StationError):
            cam.set_exposure(bad)


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_old_exposure_persists_for_exactly_the_latency(latency):
    cam = FakeMirrorBallCamera(**SMALL, latency=latency)
    cam.set_exposure(1 / 100)
    [cam.grab() for _ in range(latency + 1)]
    cam.set_exposure(1 / 1000)
    seen = [cam.grab().exposure_s for _ in range(latency + 2)]
    assert seen == [0.01] * latency + [0.001, 0.001]


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_capture_bracket_never_returns_a_stale_frame(latency):
    exposures = (1 / 2000, 1 / 250, 1 / 30)
    cam = FakeMirrorBallCamera(**SMALL, latency=latency, noise=False)
    reference = FakeMirrorBallCamera(**SMALL, latency=0, noise=False)
    bracket = cam.capture_bracket(exposures)
    assert bracket.exposures_s == tuple(cam._applied(t) for t in exposures)
    sequences = [f.sequence for f in bracket.frames]
    assert sequences == sorted(sequences)
    for frame in bracket.frames:
        # the pixels are those of the frame's own exposure, not of the one before
        np.testing.assert_array_equal(frame.pixels, reference.expose(frame.exposure_s))


def test_a_camera_that_understates_its_latency_is_still_never_stale():
    cam = FakeMirrorBallCamera(**SMALL, latency=2, noise=False)
    cam.exposure_latency = 0  # the driver believes there is none; the frames say otherwise
    reference = FakeMirrorBallCamera(**SMALL, latency=0, noise=False)
    bracket = cam.capture_bracket((1 / 4000, 1 / 60))
    for frame in bracket.frames:
        np.testing.assert_array_equal(frame.pixels, reference.expose(frame.exposure_s))


def test_a_camera_that_never_applies_the_exposure_fails_clearly():
    cam = FakeMirrorBallCamera(**SMALL, latency=50, noise=False)
    cam.exposure_latency = 0
    with pytest.raises(StaleFrameError, match="still delivered frames"):
        cam.capture_bracket((1 / 4000,))


@pytest.mark.parametrize(
    "options",
    [
        {"bits": 9},
        {"latency": -1},
        {"radius_m": 0.6},
        {"width": 2},
        {"gain": 0.0},
        {"supersample": 0},
        {"dropout_at_s": -1.0},
        {"dropout_at_s": 0.5, "dropout_s": 0.0},
    ],
)
def test_bad_settings_are_refused(options):
    with pytest.raises(StationError):
        FakeMirrorBallCamera(**{**SMALL, **options})
