"""Circles and ellipses through edge points: RANSAC, robust inliers and least-squares fits.

An ellipse is ``((cx, cy), (a, b) semi-axes, angle in degrees)`` in pixels, as the ball's
outline in :mod:`station.probe.ballfit` uses it.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["ellipse_or_circle", "ellipse_radius", "radial_residual", "ransac_circle", "robust_inliers"]


def ransac_circle(points: np.ndarray, tolerance: float, tries: int = 400) -> np.ndarray:
    """Inliers of the circle, through three of the points, that the most points lie on."""
    rng = np.random.default_rng(0)
    a, b, c = (points[rng.integers(0, len(points), tries)] for _ in range(3))
    d = 2.0 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    sa, sb, sc = (np.sum(p * p, axis=1) for p in (a, b, c))
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
        uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    r = np.hypot(a[:, 0] - ux, a[:, 1] - uy)
    usable = np.isfinite(r) & (np.abs(d) > 1e-9)
    ux, uy, r = ux[usable], uy[usable], r[usable]
    distance = np.hypot(points[None, :, 0] - ux[:, None], points[None, :, 1] - uy[:, None])
    inliers = np.abs(distance - r[:, None]) < tolerance
    return inliers[int(np.argmax(inliers.sum(axis=1)))] if len(r) else np.zeros(len(points), bool)


def ellipse_radius(ellipse, angles: np.ndarray) -> np.ndarray:
    """Distance from the ellipse's centre to its edge along each image angle."""
    _, (a, b), theta = ellipse
    t = angles - np.radians(theta)
    return a * b / np.sqrt((b * np.cos(t)) ** 2 + (a * np.sin(t)) ** 2)


def radial_residual(points: np.ndarray, ellipse) -> np.ndarray:
    (ex, ey), _, _ = ellipse
    dx, dy = points[:, 0] - ex, points[:, 1] - ey
    return np.hypot(dx, dy) - ellipse_radius(ellipse, np.arctan2(dy, dx))


def robust_inliers(points: np.ndarray, ellipse) -> np.ndarray:
    """Points within 3 robust σ (and at least half a pixel) of the ellipse fitted to them."""
    keep = np.ones(len(points), bool)
    model = ellipse
    for _ in range(4):
        if keep.sum() < 6:
            break
        model = ellipse_or_circle(points[keep]) or model
        residual = np.abs(radial_residual(points, model))
        sigma = 1.4826 * np.median(residual[keep])
        keep = residual <= max(3.0 * sigma, 0.5)
    return keep


def _circle_fit(points: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle x² + y² + D x + E y + F = 0 (Kåsa), centred for conditioning."""
    mean = points.mean(axis=0)
    x, y = (points - mean).T
    design = np.stack([x, y, np.ones_like(x)], axis=1)
    (d, e, f), *_ = np.linalg.lstsq(design, -(x * x + y * y), rcond=None)
    cx, cy = -d / 2, -e / 2
    return float(cx + mean[0]), float(cy + mean[1]), float(np.sqrt(max(cx * cx + cy * cy - f, 0.0)))


def ellipse_or_circle(points: np.ndarray):
    """An ellipse ((cx, cy), (a, b) semi-axes, angle°) through the points; a circle when too few
    or when the ellipse fit degenerates (a short arc)."""
    if len(points) >= 20:
        (ex, ey), (a, b), theta = cv2.fitEllipseDirect(points.astype(np.float32))
        if np.isfinite([ex, ey, a, b]).all() and 2 < 0.5 * max(a, b) < min(a, b):
            return ((ex, ey), (a / 2, b / 2), theta)
    if len(points) < 3:
        return None
    cx, cy, r = _circle_fit(points)
    return ((cx, cy), (r, r), 0.0) if r > 1 else None
