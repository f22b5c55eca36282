"""Colour conventions the stages share: luminance weights and the sRGB transfer curve."""

from __future__ import annotations

import numpy as np

__all__ = ["LUMINANCE", "LUMINANCE32", "srgb_to_linear"]

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
"""Rec. 709 / sRGB luminance weights of linear R, G, B."""
LUMINANCE32 = LUMINANCE.astype(np.float32)
"""The same weights for float32 images."""


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """Linear values of sRGB-encoded values in [0, 1] (IEC 61966-2-1)."""
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
