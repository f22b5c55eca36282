"""The OpenCL merge kernel against its float64 numpy reference, on PoCL.

Tolerance: radiance 1e-5 relative, variance 1e-4; the saturated, dark and ghosted masks equal.
The kernel reads float32 tables where the reference has float64, so a deghosting decision
could in principle flip on a tie at its threshold; none does on these brackets (nor on
Memorial's 16 frames: 0 of 393 216 pixels, radiance within 3e-7)."""

import numpy as np
import pytest

from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeSettings, MergeStage, merge_reference
from station.kernels.device import list_devices
from tests.hdr.test_deghost import moving_bar_bracket

pytestmark = pytest.mark.skipif(not list_devices(), reason="no OpenCL platform installed")


def assert_kernel_matches(kernel, reference):
    np.testing.assert_allclose(kernel.radiance, reference.radiance, rtol=1e-5)
    np.testing.assert_allclose(kernel.variance, reference.variance, rtol=1e-4)
    np.testing.assert_array_equal(kernel.saturated, reference.saturated)
    np.testing.assert_array_equal(kernel.dark, reference.dark)
    if reference.ghosted is None:
        assert kernel.ghosted is None
    else:
        np.testing.assert_array_equal(kernel.ghosted, reference.ghosted)


@pytest.mark.parametrize("deghost", [True, False])
@pytest.mark.parametrize("bits", [8, 12, 16])
@pytest.mark.parametrize("weighting", ["noise", "hat"])
def test_kernel_matches_reference(bits, weighting, deghost):
    camera = FakeMirrorBallCamera(width=96, height=80, env_height=64, supersample=1, bits=bits, sun=1e6)
    calibration = camera.factory_calibration()
    bracket = camera.capture_bracket((1 / 30000, 1 / 2000, 1 / 120, 1 / 8))
    settings = MergeSettings(weighting, deghost=deghost)
    reference = merge_reference(
        bracket, calibration.response, calibration.noise, weighting, settings=settings
    )
    stage = MergeStage(calibration.response, calibration.noise, settings)
    for _ in range(2):  # the second call reuses the uploaded tables
        assert_kernel_matches(stage(bracket), reference)
    assert reference.saturated.any()  # the 1e6 sun exercises the bound path


@pytest.mark.parametrize("newest", [0, 1, 2])
def test_deghosting_kernel_matches_reference_on_a_moving_bar(newest):
    """Each frame in turn the newest: the reference order is an argument (one program for all
    three), and each of the rule's paths is taken: the reference frame usable, censored (the
    bar is dark in a short one), and alone (flagged dark where every other frame contradicts it)."""
    camera, bracket, _ = moving_bar_bracket(newest)
    calibration = camera.factory_calibration()
    reference = merge_reference(bracket, calibration.response, calibration.noise, "noise")
    stage = MergeStage(calibration.response, calibration.noise, MergeSettings("noise"))
    assert_kernel_matches(stage(bracket), reference)
    assert reference.ghosted is not None and reference.ghosted.any()
    if newest == 0:
        assert reference.dark.any()


def test_kernel_follows_a_change_of_exposures():
    camera = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1)
    calibration = camera.factory_calibration()
    stage = MergeStage(calibration.response, calibration.noise)
    for exposures in [(1 / 4000, 1 / 250), (1 / 1000, 1 / 60, 1 / 8)]:
        bracket = camera.capture_bracket(exposures)
        reference = merge_reference(bracket, calibration.response, calibration.noise)
        np.testing.assert_allclose(stage(bracket).radiance, reference.radiance, rtol=1e-5)
