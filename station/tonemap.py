"""Linear HDR to 8-bit sRGB for the wall: scale by an exposure, clip, apply the sRGB curve.

``auto_exposure`` picks the scale that puts the median luminance of the given pixels
at 0.18 (photographic mid-grey, sRGB code 118). The loop fixes it from the first frame,
so brightness changes on the wall are the lighting's, not the tone mapper's.
"""

from __future__ import annotations

import numpy as np

__all__ = ["auto_exposure", "tonemap_srgb8"]

MID_GREY = 0.18
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def auto_exposure(linear_rgb: np.ndarray, mask: np.ndarray | None = None) -> float:
    """The scale that maps the median luminance of ``linear_rgb[mask]`` to mid-grey."""
    pixels = linear_rgb[mask] if mask is not None else linear_rgb.reshape(-1, 3)
    luminance = pixels @ LUMINANCE
    luminance = luminance[np.isfinite(luminance) & (luminance > 0)]
    if luminance.size == 0:
        return 1.0
    return float(MID_GREY / np.median(luminance))


def tonemap_srgb8(linear_rgb: np.ndarray, exposure: float) -> np.ndarray:
    """8-bit sRGB codes (…, 3) of ``exposure · linear_rgb``, clipped at white; NaN becomes black."""
    x = np.clip(np.nan_to_num(linear_rgb * np.float32(exposure), nan=0.0, posinf=1.0), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.rint(srgb * 255.0).astype(np.uint8)
