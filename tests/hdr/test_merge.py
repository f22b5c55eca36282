"""The merge stage against the fake camera's true radiance."""

import numpy as np
import pytest

from station.core.calibration import Calibration
from station.core.checkout import DEMO_FIXTURE
from station.core.errors import StationError
from station.drivers.fake_camera import FakeMirrorBallCamera, FilmicResponse
from station.drivers.fixture import Fixture
from station.hdr.merge import WEIGHTINGS, MergeStage, merge_reference
from station.hdr.noise import noise_from_bracket
from station.hdr.response import recover_response

PROBE = {"width": 160, "height": 160, "env_height": 128, "supersample": 2}
TWO_STOPS = (1 / 64, 1 / 16, 1 / 4)  # the calibration bracket: 3 exposures, 2 stops apart


@pytest.mark.parametrize("noise, median_tol", [(False, 0.005), (True, 0.025)])
def test_merge_recovers_true_radiance_with_honest_variance(noise, median_tol):
    """Noise-free the error is 10-bit quantisation; with noise it is shot noise, and the variance says so.

    The dark ground's blue (0.19 of green's gain) is under the noise floor in every frame:
    it is flagged dark with an upper bound instead of measured.
    """
    camera = FakeMirrorBallCamera(**PROBE, noise=noise, bits=10)
    calibration = camera.factory_calibration()
    hdr = MergeStage(calibration.response, calibration.noise)(camera.capture_bracket(TWO_STOPS))
    truth = camera.truth.radiance
    measured = ~(hdr.saturated | hdr.dark)
    assert measured[..., :2].mean() > 0.98 and measured.mean() > 0.9
    bound = np.sqrt(hdr.variance[hdr.dark])
    assert np.mean(bound >= truth[hdr.dark]) > 0.97  # the dark bound is an upper bound
    assert np.all(hdr.radiance[hdr.dark] <= bound)
    relative = np.abs(hdr.radiance - truth)[measured] / truth[measured]
    assert np.median(relative) < median_tol
    if noise:
        z = (hdr.radiance - truth)[measured] / np.sqrt(hdr.variance[measured])
        assert 0.85 < z.std() < 1.2


@pytest.fixture(scope="module")
def demo_fixture():
    """The bundled fixture's first bracket, its true calibration and the true radiance."""
    fixture = Fixture(DEMO_FIXTURE)
    truth = fixture.read(fixture.streams["camera0"]["truth"]["radiance"]).astype(np.float64)
    return fixture.bracket("camera0", 0), Calibration.load(DEMO_FIXTURE / "calib.json"), truth


def test_dark_regions_are_unbiased_and_bounded_or_flagged(demo_fixture):
    """The bundled fixture with its true calibration, on its dark ground (truth < 0.05).

    Codes under the noise floor once put the 99th percentile at 6.2× the truth and the worst
    at 14 000× (and hat weights the median at 8.7×). Measured pixels now have a median ratio
    within 5% of 1 and a 99th percentile under 2×. The rest are flagged dark: their bound (the
    variance's root) is above the truth for ≥ 99% of them, and the value they keep, the
    longest frame's reading, has a median ratio within 5% of 1 and never exceeds the bound.
    What has signal (truth > 0.2) is never flagged.
    """
    bracket, calibration, truth = demo_fixture
    dim = (truth > 0) & (truth < 0.05)
    for weighting in WEIGHTINGS:
        hdr = merge_reference(bracket, calibration.response, calibration.noise, weighting)
        ratio = hdr.radiance[dim] / truth[dim]
        flagged = hdr.dark[dim]
        bound = np.sqrt(hdr.variance[dim][flagged])
        assert abs(np.median(ratio[~flagged]) - 1) <= 0.05, weighting
        assert np.percentile(ratio[~flagged], 99) <= 2.0, weighting
        assert np.mean(bound >= truth[dim][flagged]) >= 0.99, weighting
        assert abs(np.median(ratio[flagged]) - 1) <= 0.05, weighting
        assert np.all(hdr.radiance[dim][flagged] <= bound), weighting
        assert not hdr.dark[truth > 0.2].any(), weighting


def test_merge_flags_a_sun_saturated_in_every_exposure_with_a_lower_bound():
    camera = FakeMirrorBallCamera(**PROBE, noise=False, sun=1e6)
    hdr = MergeStage(camera.factory_calibration().response)(camera.capture_bracket((1 / 480, 1 / 30)))
    assert hdr.saturated.any()
    assert np.all(np.isfinite(hdr.radiance)) and np.all(hdr.radiance > 0)
    truth = camera.truth.radiance
    assert np.all(hdr.radiance[hdr.saturated] <= truth[hdr.saturated] * 1.001)  # a lower bound


def test_merge_refuses_a_bracket_of_the_wrong_bit_depth():
    camera = FakeMirrorBallCamera(**PROBE, bits=12)
    stage = MergeStage(FakeMirrorBallCamera(**PROBE, bits=10).factory_calibration().response)
    with pytest.raises(StationError, match="12-bit codes but the calibration is for 10-bit"):
        stage(camera.capture_bracket((1 / 100,)))


def test_noise_read_off_a_bracket_matches_the_fakes_sensor():
    """Per-code noise from the frames' disagreement against the fake's true shot + read + rounding
    variance, over codes 20–90% of full scale: R and G within 25% at the median (measured
    0.84–1.0 above 20%), blue within a factor 3 (0.2–0.4: at 0.19 of green's gain it sees
    little light, where read noise and censoring hide its shot noise)."""
    camera = FakeMirrorBallCamera(**PROBE, bits=10)
    calibration = camera.factory_calibration()
    bracket = camera.capture_bracket((1 / 256, 1 / 64, 1 / 16, 1 / 4))
    measured = noise_from_bracket(bracket, calibration.response).exposure_variance(calibration.response)
    truth = calibration.noise.exposure_variance(calibration.response)
    ratio = measured[205:921] / truth[205:921]
    assert np.all(np.isfinite(ratio))
    median = np.median(ratio, axis=0)
    assert np.all(np.abs(median[:2] - 1) < 0.25) and 1 / 3 < median[2] < 2, median


def test_codes_just_above_a_black_pedestal_do_not_pass_for_signal():
    """Memorial's property on the fake: a black pedestal (16 of 255) with read noise on it.

    Calibrated as ``station calibrate`` does a recorded bracket (noise read off the frames),
    the merge's measured pixels keep a 99th percentile under 1.5× the truth and fewer than
    0.1% of them over 3×. Without the code noise at black in the estimate, pixels of no
    exposure read a few codes over the pedestal and passed for signal: 3.1% over 3×, p99 10×.
    """
    camera = FakeMirrorBallCamera(
        bits=8, width=200, height=200, env_height=128, response=FilmicResponse(pedestal=16 / 255)
    )
    bracket = camera.capture_bracket(tuple(1 / 30 / 2**k for k in reversed(range(10))))
    response = recover_response(bracket, "debevec").response
    hdr = merge_reference(bracket, response, noise_from_bracket(bracket, response))
    truth = camera.truth.radiance
    measured = ~(hdr.saturated | hdr.dark) & (truth > 0)
    ratio = hdr.radiance[measured] / truth[measured]
    ratio /= np.median(ratio)  # the response's free scale
    assert np.percentile(ratio, 99) < 1.5 and np.mean(ratio > 3) < 1e-3
