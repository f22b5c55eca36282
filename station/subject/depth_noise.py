"""Measures of a depth sensor's noise, the same on a real capture and on the fake subject, so the
fake can be held to a real Kinect (issue 14, §7):

- σ(z): the rms residual of a least-squares plane z = a + b·u + c·v over each k×k window whose
  pixels all have depth (box sums, so one pass), binned by depth;
- holes at the silhouette: of the subject's outline pixels, the fraction whose outward
  neighbour has no reading (rather than the background or the subject);
- a reference normal map for real frames, which have no truth: the normals of depth averaged
  over a wide window (an integral image, normalised by the pixels with depth), only where that
  window lies wholly on the subject.
"""

from __future__ import annotations

import cv2
import numpy as np

from station.core.frames import Intrinsics
from station.subject.normals import four_normals

__all__ = [
    "REFERENCE_WINDOW_PX",
    "plane_fit_sigma",
    "reference_normals",
    "sigma_by_depth",
    "sigma_over_z2",
    "silhouette_holes",
]

REFERENCE_WINDOW_PX = 15
"""The reference normal map's averaging window: 15 px is 2.4 cm at 0.85 m through a 525 px lens,
about ten times the Kinect's noise there and under the head's radius of curvature."""


def _box(a: np.ndarray, window: int) -> np.ndarray:
    """Sum over the window × window box around each pixel (zero past the image's edge), float64."""
    return cv2.boxFilter(a, cv2.CV_64F, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)


def plane_fit_sigma(depth: np.ndarray, window: int = 7) -> np.ndarray:
    """Per pixel, the rms residual (depth units) of the least-squares plane in depth over the
    window around it, (n − 3) degrees of freedom; NaN where any pixel of the window has no depth.

    The window is symmetric, so the plane's fit splits: the mean, and the slopes along u and v
    from Σ u·z / Σ u² and Σ v·z / Σ v²; the residual is Σ z² − n·mean² − slope terms.
    """
    if window < 3 or window % 2 == 0:
        raise ValueError(f"a plane-fit window of {window} px must be odd and at least 3")
    present = np.isfinite(depth)
    z = np.where(present, depth, 0.0).astype(np.float64)
    height, width = z.shape
    u = np.arange(width, dtype=np.float64)[None, :]
    v = np.arange(height, dtype=np.float64)[:, None]
    n = window * window
    offsets = np.arange(window) - window // 2
    second_moment = window * float(np.sum(offsets**2))  # Σ u² over the window, the same for v
    count = _box(present.astype(np.float64), window)
    total = _box(z, window)
    mean = total / n
    slope_u = (_box(z * u, window) - u * total) / second_moment
    slope_v = (_box(z * v, window) - v * total) / second_moment
    residual = _box(z * z, window) - n * mean**2 - second_moment * (slope_u**2 + slope_v**2)
    sigma = np.sqrt(np.maximum(residual, 0.0) / (n - 3))
    return np.where(count > n - 0.5, sigma, np.nan)


def sigma_by_depth(depth: np.ndarray, edges: np.ndarray, window: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """The median plane-fit σ (:func:`plane_fit_sigma`) in each depth bin between ``edges``, and
    how many windows each bin holds (NaN σ where none)."""
    sigma = plane_fit_sigma(depth, window)
    good = np.isfinite(sigma)
    which = np.digitize(depth[good], edges) - 1
    values = sigma[good]
    medians = np.full(len(edges) - 1, np.nan)
    counts = np.zeros(len(edges) - 1, int)
    for k in range(len(edges) - 1):
        inside = values[which == k]
        counts[k] = inside.size
        if inside.size:
            medians[k] = np.median(inside)
    return medians, counts


def sigma_over_z2(depth: np.ndarray, window: int = 7) -> float:
    """The median over the full windows of plane-fit σ / z²: the constant of the structured-light
    noise model σ = k · z² (per metre for depth in metres)."""
    sigma = plane_fit_sigma(depth, window)
    good = np.isfinite(sigma)
    return float(np.median(sigma[good] / depth[good] ** 2)) if good.any() else float("nan")


def silhouette_holes(subject: np.ndarray, hole: np.ndarray) -> float:
    """Of the subject's outline pixels (on the subject, with a 4-neighbour off it), the fraction
    whose off-subject neighbour has no reading (``hole``) rather than a background reading."""
    outline_hole = np.zeros(subject.shape, bool)
    outline = np.zeros(subject.shape, bool)
    for axis in (0, 1):
        for step in (1, -1):
            off = ~np.roll(subject, step, axis)
            edge = subject & off
            edge_hole = edge & np.roll(hole, step, axis)
            # np.roll wraps: the image's own border is not an outline
            border = [slice(None)] * 2
            border[axis] = slice(0, 1) if step == 1 else slice(-1, None)
            edge[tuple(border)] = False
            edge_hole[tuple(border)] = False
            outline |= edge
            outline_hole |= edge_hole
    return float(outline_hole.sum() / max(int(outline.sum()), 1))


def reference_normals(
    depth: np.ndarray, intrinsics: Intrinsics, window: int = REFERENCE_WINDOW_PX, edge_threshold: float = 0.05
) -> np.ndarray:
    """Unit normals (H, W, 3) float64 of depth averaged over ``window`` px (an integral image over
    the pixels with depth), NaN wherever the window is not wholly on the subject."""
    present = np.isfinite(depth)
    count = _box(present.astype(np.float64), window)
    mean = _box(np.where(present, depth, 0.0).astype(np.float64), window) / np.maximum(count, 1)
    inside = present & (count > window * window - 0.5)
    smooth = np.where(inside, mean, np.nan)
    return four_normals(intrinsics.back_project(smooth), smooth, edge_threshold)
