"""The OpenCL merge kernel against its float64 numpy reference, on PoCL (tolerance: 1e-5 relative)."""

import numpy as np
import pytest

from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeSettings, MergeStage, merge_reference
from station.kernels.device import list_devices

pytestmark = pytest.mark.skipif(not list_devices(), reason="no OpenCL platform installed")


@pytest.mark.parametrize("bits", [8, 12, 16])
@pytest.mark.parametrize("weighting", ["noise", "hat"])
def test_kernel_matches_reference(bits, weighting):
    camera = FakeMirrorBallCamera(width=96, height=80, env_height=64, supersample=1, bits=bits, sun=1e6)
    calibration = camera.factory_calibration()
    bracket = camera.capture_bracket((1 / 30000, 1 / 2000, 1 / 120, 1 / 8))
    reference = merge_reference(bracket, calibration.response, calibration.noise, weighting)
    stage = MergeStage(calibration.response, calibration.noise, MergeSettings(weighting))
    for _ in range(2):  # the second call reuses the uploaded tables
        kernel = stage(bracket)
        np.testing.assert_allclose(kernel.radiance, reference.radiance, rtol=1e-5)
        np.testing.assert_allclose(kernel.variance, reference.variance, rtol=1e-4)
        np.testing.assert_array_equal(kernel.saturated, reference.saturated)
        np.testing.assert_array_equal(kernel.dark, reference.dark)
    assert reference.saturated.any()  # the 1e6 sun exercises the bound path


def test_kernel_follows_a_change_of_exposures():
    camera = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1)
    calibration = camera.factory_calibration()
    stage = MergeStage(calibration.response, calibration.noise)
    for exposures in [(1 / 4000, 1 / 250), (1 / 1000, 1 / 60, 1 / 8)]:
        bracket = camera.capture_bracket(exposures)
        reference = merge_reference(bracket, calibration.response, calibration.noise)
        np.testing.assert_allclose(stage(bracket).radiance, reference.radiance, rtol=1e-5)
