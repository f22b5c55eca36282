"""The visual hull's texture blend: the colour of a hull point X from the views that see it,
weighted as in Buehler, Bosse, McMillan, Gortler & Cohen 2001, "Unstructured Lumigraph
Rendering", for the view-dependent texturing of Matusik, Buehler, Raskar, Gortler & McMillan
2000, "Image-Based Visual Hulls" (:mod:`station.subject.hull.texture` says when a view sees X).

A view can see X only where every pixel that X's bilinear sample in it weighs (by over
``FOOTPRINT_WEIGHT``) is on its silhouette (:func:`on_silhouettes`): stricter than "X projects
onto the silhouette", since a view that sees X at its silhouette's rim, edge-on, would blend in
its background there. Among the views that see X, the ``blended`` ones with the smallest angle
penalty p_k — the angle at X between the rays to the virtual camera's centre and to camera k's —
are blended with the Unstructured Lumigraph's k-nearest weights

    w_k = (1 − p_k / p_next) / p_k,    normalised to sum 1,

with p_next the penalty of the next view that sees X (π when there is none). A weight falls to
zero as its view leaves the nearest ``blended``, so there is no seam where the set changes, and
the 1 / p_k factor gives all the weight to a view whose ray is the virtual ray (Buehler et al.'s
epipole consistency: a virtual camera at a real one gives that camera's pixels). Colours are
sampled bilinearly (``cv2.remap``, pixel (i, j) centred at (i, j)).
"""

from __future__ import annotations

import cv2
import numpy as np

from station.subject.hull.projection import Geometry
from station.subject.hull.silhouettes import Views

__all__ = ["FOOTPRINT_WEIGHT", "MIN_PENALTY_RAD", "blend_colours", "on_silhouettes"]

MIN_PENALTY_RAD = 1e-9
"""The smallest angle penalty a weight divides by (a view whose ray is the virtual ray)."""
FOOTPRINT_WEIGHT = 1e-3
"""A view samples a point only where every pixel that its bilinear sample weighs by more than
this is on the silhouette (so a view never mixes in the background at its silhouette's rim)."""
REMAP_WIDTH = 1024
"""Points are sampled ``REMAP_WIDTH`` to a row: ``cv2.remap`` takes maps under 32767 wide."""


def on_silhouettes(views: Views, geometry: Geometry) -> np.ndarray:
    """Where each point (N, n) samples only silhouette pixels in each view: every pixel that its
    bilinear sample weighs by more than ``FOOTPRINT_WEIGHT`` is on the silhouette.

    Pixel i weighs max(0, 1 − |x − i|), more than ε from i = floor(x + ε) to floor(x + 1 − ε):
    one column or two, and one row or two. Each view's silhouette is stacked with its erosions
    by those footprints (anchored at the top left), so each point takes one lookup."""
    on = np.zeros(geometry.pixel.shape, bool)
    for index, mask in enumerate(views.silhouettes):
        height, width = mask.shape
        right = np.zeros_like(mask)
        right[:, :-1] = mask[:, :-1] & mask[:, 1:]
        down = np.zeros_like(mask)
        down[:-1] = mask[:-1] & mask[1:]
        square = np.zeros_like(mask)
        square[:-1] = right[:-1] & right[1:]
        footprints = np.stack([mask, right, down, square]).ravel()
        x, y = geometry.xy_px[index]
        column, row = np.floor(x + FOOTPRINT_WEIGHT), np.floor(y + FOOTPRINT_WEIGHT)
        wide = np.floor(x + 1 - FOOTPRINT_WEIGHT) > column
        tall = np.floor(y + 1 - FOOTPRINT_WEIGHT) > row
        inside = (geometry.pixel[index] >= 0) & (column >= 0) & (row >= 0)  # the far sides: the erosions
        flat = ((wide + 2 * tall) * height + row) * width + column
        on[index] = inside & footprints[np.where(inside, flat, 0).astype(np.intp)]
    return on


def blend_colours(views: Views, geometry: Geometry, seen: np.ndarray, blended: int) -> tuple[np.ndarray, int]:
    """The colour (n, 3) of each hull point, in the geometry's float type, blended from the
    ``blended`` views nearest in angle among those that see it (``seen`` (N, n)) with the
    Unstructured Lumigraph's weights (the module docstring); a point that no view sees takes the
    nearest view in angle whose image it lies in. And how many points no view sees."""
    dtype = geometry.points_m.dtype
    penalty = _penalties(geometry)
    weights = _weights(np.where(seen, penalty, np.inf), blended)
    unseen = np.flatnonzero(~seen.any(axis=0))
    in_image = geometry.pixel[:, unseen] >= 0
    fallback = np.argmin(np.where(in_image, penalty[:, unseen], np.inf), axis=0)
    weights[fallback, unseen] = in_image[fallback, np.arange(unseen.size)]
    colour = np.zeros((geometry.rows.size, 3), dtype)
    for index, image in enumerate(views.colours):
        used = np.flatnonzero(weights[index] > 0)
        if used.size:
            colour[used] += weights[index, used, None] * _bilinear(image, geometry.xy_px[index][:, used])
    return colour, int(unseen.size)


def _penalties(geometry: Geometry) -> np.ndarray:
    """The angle (N, n) at each point between the rays to the virtual centre and to each camera,
    in float64 whatever the optics' type (so that it is 0 to 1e-8 where the two rays are one),
    from the dot products of the centres C with the points X: |C − X|² = C·C − 2 C·X + X·X."""
    points = geometry.points_m.astype(np.float64)
    rig = geometry.optics.rig
    centres = np.stack([rig.virtual.pose.centre_m, *(c.pose.centre_m for c in rig.cameras)])
    with_points = centres @ points  # (N + 1, n)
    with_centres = centres @ centres.T
    squared = np.einsum("in,in->n", points, points)
    to_virtual = with_centres[0, 0] - 2 * with_points[0] + squared
    to_cameras = np.diag(with_centres)[1:, None] - 2 * with_points[1:] + squared
    dot = with_centres[0, 1:, None] - with_points[0] - with_points[1:] + squared
    cosine = dot / np.sqrt(to_virtual * to_cameras)
    return np.arccos(np.clip(cosine, -1.0, 1.0)).astype(geometry.points_m.dtype)


def _weights(penalty: np.ndarray, views: int) -> np.ndarray:
    """The Unstructured Lumigraph's normalised k-nearest weights (N, n) of the penalties (inf
    for a view that does not see the point); all 0 for a point no view sees."""
    if views < len(penalty):
        next_penalty = np.partition(penalty, views, axis=0)[views]
    else:
        next_penalty = np.full(penalty.shape[1], np.inf, penalty.dtype)
    next_penalty = np.minimum(next_penalty, np.pi)
    with np.errstate(invalid="ignore"):
        raw = (1.0 - penalty / next_penalty) / np.maximum(penalty, MIN_PENALTY_RAD)
    raw = np.where(penalty < next_penalty, raw, 0.0)  # inf (unseen) and the views past the nearest
    total = raw.sum(axis=0)
    return np.divide(raw, total, out=np.zeros_like(raw), where=total > 0)


def _bilinear(image: np.ndarray, xy_px: np.ndarray) -> np.ndarray:
    """``image`` (H, W, 3) float32 sampled bilinearly at pixels (2, n), (n, 3) in their float type."""
    count = xy_px.shape[1]
    rows = -(-count // REMAP_WIDTH)
    maps = np.full((2, rows * REMAP_WIDTH), -1.0, np.float32)
    maps[:, :count] = xy_px
    shape = (rows, REMAP_WIDTH)
    sampled = cv2.remap(
        image,
        maps[0].reshape(shape),
        maps[1].reshape(shape),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return sampled.reshape(-1, 3)[:count].astype(xy_px.dtype)
