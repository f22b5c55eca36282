"""Response recovery against the fake camera's true curves, and on the real Memorial sequence.

The error in stops is the RMS over the codes the data constrained of
log2(recovered inverse response) − log2(true), after removing the one free scale per
channel (tests/test_response.py::_stops_error).
"""

from dataclasses import replace

import numpy as np
import pytest

from station.core.calibration import NoiseModel
from station.core.errors import StationError
from station.core.frames import Bracket
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.files import FilesCamera
from station.hdr.merge import merge_reference
from station.hdr.response import (
    RESPONSE_METHODS,
    black_level,
    cross_exposure_consistency,
    opencv_response,
    recover_response,
)

TWO_STOPS = (1 / 64, 1 / 16, 1 / 4)
GREY = (0, 388, 12, 12)  # the sky scene's grey card, seen past the ball in the lower-left corner
CHECK = (388, 388, 12, 12)  # the same card in the lower-right corner: pixels the balance never saw


def _stops_error(fit, truth_table) -> np.ndarray:
    errors = []
    for c in range(3):
        lo, hi = fit.constrained_codes[c]
        d = np.log2(fit.response.table[lo : hi + 1, c]) - np.log2(truth_table[lo : hi + 1, c])
        errors.append(np.sqrt(np.mean((d - d.mean()) ** 2)))
    return np.array(errors)


@pytest.fixture(scope="module", params=[False, True], ids=["clean", "noisy"])
def fake_bracket(request):
    camera = FakeMirrorBallCamera(width=400, height=400, noise=request.param, bits=10, env="sky")
    return request.param, camera, camera.capture_bracket(TWO_STOPS)


def test_debevec_recovers_the_true_curves(fake_bracket):
    """≤ 0.01 stops RMS clean, ≤ 0.02 noisy (OpenCV's defaults measured 0.08–0.11 noisy here)."""
    noisy, camera, bracket = fake_bracket
    fit = recover_response(bracket, "debevec")
    error = _stops_error(fit, camera.factory_calibration().response.table)
    assert np.all(error <= (0.02 if noisy else 0.01)), error
    assert all(fit.monotonic)


def test_mitsunaga_nayar_recovers_clean_curves():
    """≤ 0.01 stops on a bracket a stop longer than TWO_STOPS: blue, at 0.19 of green's gain, reaches
    only the lower half of its codes in TWO_STOPS (0.012 stops there)."""
    camera = FakeMirrorBallCamera(width=400, height=400, noise=False, bits=10, env="sky")
    fit = recover_response(camera.capture_bracket(tuple(2 * t for t in TWO_STOPS)), "mitsunaga")
    assert np.all(_stops_error(fit, camera.factory_calibration().response.table) <= 0.01)
    assert all(1 <= d["degree"] <= 10 for d in fit.details)


def test_robertson_is_within_its_known_bias():
    """Robertson carries a bias (OpenCV's measured ~0.13 stops here); ours stays under 0.25 and finite
    (0.13–0.22, the worst on the under-exposed blue)."""
    camera = FakeMirrorBallCamera(width=400, height=400, noise=True, bits=10, env="sky")
    fit = recover_response(camera.capture_bracket(TWO_STOPS), "robertson")
    assert np.all(np.isfinite(fit.response.table))
    assert np.all(_stops_error(fit, camera.factory_calibration().response.table) <= 0.25)


def test_grey_patch_balance_removes_the_colour_cast(fake_bracket):
    """Balanced on one view of the grey card, another view of it has channel ratios 1 within 1%."""
    bracket = fake_bracket[2]
    fit = recover_response(bracket, "debevec", grey=GREY)
    hdr = merge_reference(bracket, fit.response, NoiseModel())
    x, y, w, h = CHECK
    patch = hdr.radiance[y : y + h, x : x + w].reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(patch / patch[1], 1.0, atol=0.01)


def test_merged_radiance_with_recovered_curves_matches_truth(fake_bracket):
    """Median relative error ≤ 0.5% clean and ≤ 2.5% noisy, after the one global scale."""
    noisy, camera, bracket = fake_bracket
    fit = recover_response(bracket, "debevec", grey=GREY)
    hdr = merge_reference(bracket, fit.response, NoiseModel())
    truth = camera.truth.radiance
    measured = ~(hdr.saturated | hdr.dark)
    scale = np.median(hdr.radiance[measured] / truth[measured])
    relative = np.abs(hdr.radiance / scale - truth)[measured] / truth[measured]
    assert np.median(relative) <= (0.025 if noisy else 0.005)


def _channel_scales(hdr, truth) -> list[float]:
    measured = ~(hdr.saturated | hdr.dark)
    return [float(np.median((hdr.radiance[..., c] / truth[..., c])[measured[..., c]])) for c in range(3)]


def test_the_camera_balance_leaves_no_colour_cast_without_a_patch(fake_bracket):
    """Equal exposure at the mid code: R/G and B/G of the whole merge are within 1% of truth."""
    _, camera, bracket = fake_bracket
    fit = recover_response(bracket, "debevec")
    assert fit.white.startswith("camera")
    scale = _channel_scales(merge_reference(bracket, fit.response, NoiseModel()), camera.truth.radiance)
    assert abs(scale[0] / scale[1] - 1) < 0.01 and abs(scale[2] / scale[1] - 1) < 0.01


def test_a_channel_that_clips_in_few_pixels_keeps_the_camera_balance():
    """The Memorial case on the fake: green clips in half the longest frame, blue (0.19 of
    green's gain) in one pixel of 40 000.

    Balancing at each channel's clipping point cast this merge (R/G 0.53, B/G 0.22 of
    truth; on Memorial B/G came out 10.5 where the frames show 0.7); the mid-grey balance
    stays within 1%.
    """
    camera = FakeMirrorBallCamera(width=200, height=200, env_height=128, bits=10, env="sky", sun=30.0)
    bracket = camera.capture_bracket((1 / 32, 1 / 8, 1 / 2))
    clipped = (bracket.frames[-1].pixels >= 1014).mean(axis=(0, 1))
    assert clipped[1] > 0.3 and clipped[2] < 1e-3
    fit = recover_response(bracket, "debevec")
    scale = _channel_scales(merge_reference(bracket, fit.response, NoiseModel()), camera.truth.radiance)
    assert abs(scale[0] / scale[1] - 1) < 0.01 and abs(scale[2] / scale[1] - 1) < 0.01


@pytest.mark.parametrize("method", list(RESPONSE_METHODS))
def test_one_exposure_is_refused(method):
    camera = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1)
    with pytest.raises(StationError, match="at least two exposures"):
        recover_response(camera.capture_bracket((1 / 100,)), method)


def test_unknown_method_and_bad_patch_are_refused():
    camera = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1)
    bracket = camera.capture_bracket((1 / 400, 1 / 100, 1 / 25))
    with pytest.raises(StationError, match="unknown response method"):
        recover_response(bracket, "guess")
    with pytest.raises(StationError, match="does not lie inside"):
        recover_response(bracket, "debevec", grey=(60, 60, 10, 10))


def test_black_pedestal_is_found_only_where_there_is_one():
    camera = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1, noise=False)
    bracket = camera.capture_bracket((1 / 400, 1 / 100))
    assert black_level(bracket) == (0.0, 0.0, 0.0)
    lifted = Bracket.of([replace(f, pixels=np.full_like(f.pixels, 17)) for f in bracket.frames])
    assert black_level(lifted) == (17.0, 17.0, 17.0)


@pytest.fixture(scope="module")
def memorial(shared_data):
    return FilesCamera(str(shared_data / "memorial")).capture_bracket()


def test_memorial_calibrates_consistently(memorial):
    """Cross-exposure consistency on real data: our Debevec against OpenCV's on the same input."""
    ours = cross_exposure_consistency(memorial, recover_response(memorial, "debevec").response)
    theirs = cross_exposure_consistency(memorial, opencv_response(memorial, "debevec"))
    assert np.all(np.isfinite(ours)) and max(ours) < 0.35
    assert np.mean(ours) <= np.mean(theirs) * 1.05
