"""Stiff and extreme inputs to response recovery and merging: finite output or a clear error."""

import numpy as np
import pytest

from station.core.calibration import InverseResponse, NoiseModel
from station.core.errors import StationError
from station.core.frames import Bracket, Frame
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeStage, merge_reference
from station.hdr.response import ChannelSamples, MitsunagaOptions, mitsunaga_nayar_1999, recover_response

SMALL = {"width": 128, "height": 128, "env_height": 64, "supersample": 1}


def _finite_monotonic(fit) -> None:
    table = fit.response.table
    assert np.all(np.isfinite(table)) and np.all(table >= 0)
    assert np.all(np.diff(table, axis=0) >= 0)


@pytest.fixture(scope="module")
def bracket():
    return FakeMirrorBallCamera(**SMALL).capture_bracket((1 / 64, 1 / 16, 1 / 4))


@pytest.mark.parametrize("smoothness", [0.1, 1.0, 10.0, 100.0, 1e3, 1e4])
def test_debevec_lambda_sweep_stays_finite_and_monotonic(bracket, smoothness):
    _finite_monotonic(recover_response(bracket, "debevec", smoothness=smoothness, samples=4000))


def test_debevec_refuses_an_absurd_lambda(bracket):
    with pytest.raises(StationError, match="smoothness"):
        recover_response(bracket, "debevec", smoothness=0.0)


@pytest.mark.parametrize("method", ["debevec", "mitsunaga", "robertson"])
def test_two_exposures_are_enough(method):
    camera = FakeMirrorBallCamera(**SMALL)
    _finite_monotonic(recover_response(camera.capture_bracket((1 / 30, 1 / 8)), method, samples=4000))


@pytest.mark.parametrize("ratio", [1.05, 1e5])
@pytest.mark.parametrize("method", ["debevec", "mitsunaga", "robertson"])
def test_extreme_exposure_ratios_give_a_curve_or_a_clear_error(method, ratio):
    camera = FakeMirrorBallCamera(**SMALL, sun=0.0)
    exposures = (1e-5, 1e-5 * ratio) if ratio > 2 else (1 / 16, 1 / 16 * ratio)
    try:
        fit = recover_response(camera.capture_bracket(exposures), method, samples=4000)
    except StationError as exc:
        assert "exposure" in str(exc) or "pixel" in str(exc)
    else:
        _finite_monotonic(fit)


@pytest.mark.parametrize("bits", [8, 10, 12, 14, 16])
def test_every_bit_depth_calibrates_and_merges(bits):
    camera = FakeMirrorBallCamera(**SMALL, bits=bits, noise=False)
    bracket = camera.capture_bracket((1 / 64, 1 / 16, 1 / 4))
    fit = recover_response(bracket, "debevec", samples=4000)
    assert fit.response.table.shape == (1 << bits, 3)
    _finite_monotonic(fit)
    hdr = MergeStage(fit.response, NoiseModel())(bracket)
    assert np.all(np.isfinite(hdr.radiance)) and np.all(np.isfinite(hdr.variance))


def _flat_bracket(code: int, bits: int = 10) -> Bracket:
    return Bracket.of(
        [
            Frame(np.full((16, 16, 3), code, np.uint16), bits, t, 1.0, 0.0, k, "flat")
            for k, t in enumerate((1e-3, 4e-3, 1.6e-2))
        ]
    )


@pytest.mark.parametrize("code", [0, 1023])
def test_all_black_or_all_saturated_brackets_cannot_calibrate(code):
    with pytest.raises(StationError):
        recover_response(_flat_bracket(code), "debevec")


@pytest.mark.parametrize("code, flag", [(0, "dark"), (1023, "saturated")])
def test_all_black_or_all_saturated_brackets_merge_to_flagged_bounds(code, flag):
    """Saturated: the lower bound as the value; black: what the longest frame read (0), with the
    upper bound as the variance's root. Both finite and flagged."""
    hdr = merge_reference(_flat_bracket(code), InverseResponse.linear(10), NoiseModel())
    assert getattr(hdr, flag).all()
    assert np.all(np.isfinite(hdr.radiance)) and np.all(hdr.radiance >= 0)
    assert np.all(np.isfinite(hdr.variance)) and np.all(hdr.variance > 0)
    assert np.all(hdr.radiance > 0) == (flag == "saturated")


def test_a_degree_ten_polynomial_is_finite(bracket):
    flat = np.stack([f.pixels.reshape(-1, 3)[::7] for f in bracket.frames], axis=1)
    log_t = np.log(bracket.exposures_s)
    samples = ChannelSamples(flat[..., 1].astype(np.int64), log_t, 1023)
    fit = mitsunaga_nayar_1999(samples, options=MitsunagaOptions(degree=10))
    assert np.all(np.isfinite(fit.log_exposure[np.isfinite(fit.log_exposure)]))
    assert fit.detail["degree"] == 10


@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_exposure_times_are_refused_before_any_arithmetic(bad):
    frames = [Frame(np.zeros((4, 4, 3), np.uint8), 8, t, 1.0, 0.0, k, "x") for k, t in enumerate((1e-3, bad))]
    with pytest.raises(StationError, match="must be positive and finite"):
        Bracket.of(frames)


def test_duplicate_times_and_mismatched_frames_are_refused():
    a = Frame(np.zeros((4, 4, 3), np.uint8), 8, 1e-3, 1.0, 0.0, 0, "x")
    with pytest.raises(StationError, match="twice"):
        Bracket.of([a, Frame(np.zeros((4, 4, 3), np.uint8), 8, 1e-3, 1.0, 0.0, 1, "x")])
    with pytest.raises(StationError, match="differ in size"):
        Bracket.of([a, Frame(np.zeros((4, 5, 3), np.uint8), 8, 2e-3, 1.0, 0.0, 1, "x")])
    with pytest.raises(StationError, match="differ in size"):
        Bracket.of([a, Frame(np.zeros((4, 4, 4), np.uint8), 8, 2e-3, 1.0, 0.0, 1, "x")])
    with pytest.raises(StationError, match="bit depth"):
        Bracket.of([a, Frame(np.zeros((4, 4, 3), np.uint16), 10, 2e-3, 1.0, 0.0, 1, "x")])
