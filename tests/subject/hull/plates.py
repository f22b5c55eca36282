"""A scene for the silhouette tests whose mask is known exactly: a smooth random plate with a
body (an ellipse and a round head) pasted in, as noise-free float codes, and the sensor noise that
makes uint8 codes of them."""

from __future__ import annotations

import numpy as np

from station.core.frames import Intrinsics

WIDTH, HEIGHT = 160, 120
LENS = Intrinsics(150.0, 150.0, (WIDTH - 1) / 2, (HEIGHT - 1) / 2, WIDTH, HEIGHT)
NOISE_CODES = 2.0
"""The sensor noise σ the scenes' codes get, in codes."""


def smooth_colours(xs: np.ndarray, ys: np.ndarray, seed: int, low: float, high: float) -> np.ndarray:
    """A smooth random colour field (codes, float) at pixel positions ``xs``, ``ys``."""
    rng = np.random.default_rng(seed)
    field = np.zeros((*xs.shape, 3))
    for _ in range(6):
        k = rng.uniform(0.02, 0.12, 2)
        field += rng.uniform(-1, 1, 3) * np.sin(k[0] * xs + k[1] * ys + rng.uniform(0, 2 * np.pi))[..., None]
    field = (field - field.min()) / (field.max() - field.min())
    return low + (high - low) * field


def body_mask(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """A body: an ellipse with a round head on top."""
    body = ((xs - 80) / 30) ** 2 + ((ys - 72) / 38) ** 2 <= 1
    return body | (((xs - 80) / 13) ** 2 + ((ys - 22) / 13) ** 2 <= 1)


def pasted_scene(xs=None, ys=None):
    """Plate codes, frame codes (the shape pasted in) and the shape's mask, noise-free floats."""
    if xs is None:
        xs, ys = LENS.pixel_centres()
    plate = smooth_colours(xs, ys, 1, 40, 220)
    mask = body_mask(xs, ys)
    frame = np.where(mask[..., None], smooth_colours(xs, ys, 2, 15, 240), plate)
    return plate, frame, mask


def noisy_codes(values: np.ndarray, rng: np.random.Generator, noise: float = NOISE_CODES) -> np.ndarray:
    return np.clip(np.rint(values + rng.normal(0.0, noise, values.shape)), 0, 255).astype(np.uint8)
