"""What lies inside the image-based visual hull (Matusik, Buehler, Raskar, Gortler & McMillan
2000, "Image-Based Visual Hulls"), as its depth and its texture both test it: the rig's volume
box, which a line enters and leaves by a slab test, and a view's silhouette cone, the union of
its silhouette pixels' square pyramids from ``NEAR_M`` in front of the camera on
(:mod:`station.subject.hull.depth` states the definitions). One version of each, so that the
texture's occlusion test judges "inside" exactly as the depth's walk does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NEAR_M", "box_interval", "in_cone"]

NEAR_M = 0.05
"""Nothing nearer than 5 cm in front of a camera (the virtual one included) is part of the hull:
it keeps each ray's image in every view finite."""


def box_interval(
    origin: np.ndarray, directions: np.ndarray, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The parameter interval (near, far) of each line origin + u · d (origin (3,), directions
    (..., 3)) inside the box from corner ``low`` to ``high`` (a slab test); near > far for a line
    that misses it. A zero component of d makes a slab ±∞ (fmin/fmax skip the NaN of a line
    lying in a slab's plane)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / directions
        to_low, to_high = (low - origin) * inverse, (high - origin) * inverse
    near = np.fmax.reduce(np.fmin(to_low, to_high), axis=-1)
    far = np.fmin.reduce(np.fmax(to_low, to_high), axis=-1)
    return near, far


def in_cone(
    homogeneous: tuple[np.ndarray, np.ndarray, np.ndarray], silhouette: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whether points lie inside one view's cone, from their homogeneous pixels (x, y, z) there
    (arrays of one shape; z is the point's z in the view): at least ``NEAR_M`` in front of the
    camera, with their nearest pixel (⌊x / z + ½⌋, ⌊y / z + ½⌋) inside the image and on the
    ``silhouette`` (bool (H, W)). Returns that and the nearest pixel's column and row (floats,
    not finite where z is 0)."""
    x, y, z = homogeneous
    with np.errstate(divide="ignore", invalid="ignore"):
        column, row = np.floor(x / z + 0.5), np.floor(y / z + 0.5)
    height, width = silhouette.shape
    seen = (z >= NEAR_M) & (column >= 0) & (column < width) & (row >= 0) & (row < height)
    rows, columns = (np.where(seen, index, 0).astype(np.intp) for index in (row, column))
    return seen & silhouette[rows, columns], column, row
