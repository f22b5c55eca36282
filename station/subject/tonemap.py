"""Linear HDR to 8-bit sRGB for the wall: scale by an exposure, clip at white, apply the sRGB curve.

``auto_exposure`` picks the scale that puts the median luminance of the given pixels
at 0.18 (photographic mid-grey, sRGB code 118). The loop fixes it from the first frame,
so brightness changes on the wall are the lighting's, not the tone mapper's.

The curve is looked up rather than computed: a table indexed by the top 19 bits of the
scaled float32 (sign, exponent and 10 mantissa bits, so every bin is 0.1% wide in value)
holds the code of each bin's centre. It is within one code of the exact curve, off by
one in 0.8% of values, and 3× faster than evaluating the power (``station bench loop``);
NaN and negative values land in bins that hold 0, +inf in one that holds 255.
"""

from __future__ import annotations

import numpy as np

from station.core.colour import LUMINANCE32, srgb8_exact

__all__ = ["auto_exposure", "tonemap_srgb8"]

MID_GREY = 0.18
_DROPPED_BITS = 13


def auto_exposure(linear_rgb: np.ndarray, mask: np.ndarray | None = None) -> float:
    """The scale that maps the median luminance of ``linear_rgb[mask]`` to mid-grey."""
    pixels = linear_rgb[mask] if mask is not None else linear_rgb.reshape(-1, 3)
    luminance = pixels @ LUMINANCE32
    luminance = luminance[np.isfinite(luminance) & (luminance > 0)]
    if luminance.size == 0:
        return 1.0
    return float(MID_GREY / np.median(luminance))


def _code_table() -> np.ndarray:
    bins = np.arange(1 << (32 - _DROPPED_BITS), dtype=np.uint32) << _DROPPED_BITS
    centres = (bins | (1 << (_DROPPED_BITS - 1))).view(np.float32)
    with np.errstate(invalid="ignore"):  # the NaN bins' bit patterns include signalling NaNs
        table = srgb8_exact(centres.astype(np.float64))
    table[np.uint32(0x7F800000) >> _DROPPED_BITS] = 255  # +inf shares its bin with NaNs
    return table


_CODES = _code_table()


def tonemap_srgb8(linear_rgb: np.ndarray, exposure: float) -> np.ndarray:
    """8-bit sRGB codes (…, 3) of ``exposure · linear_rgb``, clipped at white; NaN becomes black."""
    scaled = np.ascontiguousarray(linear_rgb, dtype=np.float32) * np.float32(exposure)
    return _CODES[scaled.view(np.uint32) >> _DROPPED_BITS]
