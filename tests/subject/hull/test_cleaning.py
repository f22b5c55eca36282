"""Cleaning a raw foreground on the silhouette's box against the same steps over the whole image."""

from __future__ import annotations

import cv2
import numpy as np

from station.subject.hull.cleaning import clean_silhouette
from tests.subject.hull.plates import LENS, body_mask


def test_cleaning_on_the_box_is_cleaning_the_whole_image():
    """Speckle, a small blob, an enclosed hole, a hole open to the border and a crack, the
    subject touching the image's edge: the same silhouette as each step over the whole image."""
    rng = np.random.default_rng(17)
    xs, ys = LENS.pixel_centres()
    raw = body_mask(xs, ys) | (((xs - 150) / 14) ** 2 + ((ys - 100) / 30) ** 2 <= 1)  # reaches the edge
    raw &= ~((((xs - 80) / 8) ** 2 + ((ys - 75) / 10) ** 2 <= 1) | ((np.abs(xs - 150) < 2) & (ys > 95)))
    raw[:, 79] &= ys[:, 79] < 60  # a crack down the body
    raw |= rng.random(raw.shape) < 0.01
    raw[5:8, 10:13] = True  # a blob under min_blob_fraction
    settings = {"open_px": 1, "close_px": 3, "min_blob_fraction": 0.002, "fill_holes": True}
    whole = cv2.morphologyEx(raw.astype(np.uint8), cv2.MORPH_OPEN, _disc(1))
    whole = cv2.morphologyEx(whole, cv2.MORPH_CLOSE, _disc(3))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(whole, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= 0.002 * whole.size
    keep[0] = False
    whole = keep[labels].astype(np.uint8)
    outside = np.pad(1 - whole, 1, constant_values=1)
    cv2.floodFill(outside, None, (0, 0), 0)
    whole |= outside[1:-1, 1:-1]
    np.testing.assert_array_equal(clean_silhouette(raw, **settings), whole.astype(bool))


def _disc(radius_px: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
