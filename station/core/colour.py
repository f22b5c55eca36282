"""Colour conventions the stages share: luminance weights and the sRGB transfer curve
(IEC 61966-2-1), both ways: :func:`srgb_to_linear` and :func:`srgb8_exact`."""

from __future__ import annotations

import numpy as np

__all__ = ["LUMINANCE", "LUMINANCE32", "srgb8_exact", "srgb_to_linear"]

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
"""Rec. 709 / sRGB luminance weights of linear R, G, B."""
LUMINANCE32 = LUMINANCE.astype(np.float32)
"""The same weights for float32 images."""


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """Linear values of sRGB-encoded values in [0, 1] (IEC 61966-2-1)."""
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def srgb8_exact(linear: np.ndarray) -> np.ndarray:
    """The sRGB curve's 8-bit codes of linear values, clipped to [0, 1]; NaN becomes black."""
    with np.errstate(invalid="ignore", over="ignore"):
        x = np.clip(np.nan_to_num(linear, nan=0.0, posinf=1.0), 0.0, 1.0)
        srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.rint(srgb * 255.0).astype(np.uint8)
