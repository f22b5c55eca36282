"""The merge stage against the fake camera's true radiance."""

import numpy as np
import pytest

from station.core.errors import StationError
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeStage

PROBE = {"width": 160, "height": 160, "env_height": 128, "supersample": 2}
TWO_STOPS = (1 / 64, 1 / 16, 1 / 4)  # the calibration bracket: 3 exposures, 2 stops apart


@pytest.mark.parametrize("noise, median_tol", [(False, 0.005), (True, 0.025)])
def test_merge_recovers_true_radiance_with_honest_variance(noise, median_tol):
    """Noise-free the error is 10-bit quantisation; with noise it is shot noise, and the variance says so."""
    camera = FakeMirrorBallCamera(**PROBE, noise=noise, bits=10)
    calibration = camera.factory_calibration()
    hdr = MergeStage(calibration.response, calibration.noise)(camera.capture_bracket(TWO_STOPS))
    truth = camera.truth.radiance
    measured = ~(hdr.saturated | hdr.dark)
    assert measured.mean() > 0.98
    relative = np.abs(hdr.radiance - truth)[measured] / truth[measured]
    assert np.median(relative) < median_tol
    if noise:
        z = (hdr.radiance - truth)[measured] / np.sqrt(hdr.variance[measured])
        assert 0.85 < z.std() < 1.2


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
