"""The tone map: mid-grey exposure, no NaN, the table against the exact sRGB curve."""

import numpy as np
import pytest

from station.core.colour import srgb8_exact
from station.subject.tonemap import MID_GREY, auto_exposure, tonemap_srgb8


def test_tonemap_puts_the_median_at_mid_grey_and_never_emits_nan():
    linear = np.full((4, 4, 3), 7.0, np.float32)
    linear[0, 0] = np.nan
    exposure = auto_exposure(linear)
    assert exposure == pytest.approx(MID_GREY / 7.0)
    codes = tonemap_srgb8(linear, exposure)
    assert codes.dtype == np.uint8 and codes[0, 0].tolist() == [0, 0, 0]
    assert 117 <= codes[1, 1, 0] <= 119


def test_the_tone_curve_table_is_within_one_code_of_the_exact_curve():
    rng = np.random.default_rng(3)
    linear = rng.lognormal(-2.0, 2.0, (256, 256, 3)).astype(np.float32)
    linear[0, :6, 0] = [np.nan, np.inf, -np.inf, -1.0, 0.0, 1e30]
    codes = tonemap_srgb8(linear, 1.7)
    exact = srgb8_exact(linear.astype(np.float64) * np.float32(1.7))
    difference = np.abs(codes.astype(int) - exact)
    assert difference.max() <= 1 and difference.mean() < 0.02
    assert codes[0, :6, 0].tolist() == [0, 255, 0, 0, 0, 255]
