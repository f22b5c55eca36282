"""Find the mirror ball's outline in a probe photo, to a fraction of a pixel.

A pinhole camera sees a sphere's outline as an ellipse (a circle on the optical axis).
The fit runs on log luminance, so the step that the ball's reflectance (< 1 for a real
chrome ball) makes at the rim has the same size in bright and dark surroundings:

1. coarse: Hough circle candidates on a copy at most 512 pixels wide;
2. fine, per candidate: the radial log-luminance profile along several hundred rays is
   searched for its steepest step within a band around the current outline, to a tenth
   of a pixel (a parabola through the peak); a robust fit (circle first, then an
   ellipse) keeps the points within 3 robust σ of the model, and the band narrows;
3. the candidate whose inliers cover the most of the outline with the strongest steps
   wins.

Rays that leave the image (a ball cut by the frame) or touch clipped pixels (a saturated
rim) are not used, so the outline is fitted from the rest of the arc. With intrinsics,
:meth:`BallOutline.geometry` turns the edge points into the ball's silhouette cone and
so d/R (see :meth:`station.core.mirrorball.BallGeometry.from_silhouette`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from station.core.colour import LUMINANCE32
from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry

__all__ = ["BallOutline", "find_ball"]

COARSE_SIZE = 512
MIN_COVERAGE = 0.4
"""Fewer inlier rays than this fraction of the outline is not a ball."""
MAX_RMS_PX, MAX_RMS_FRACTION = 0.75, 0.003
"""A rim scatters its edge points by less than this (pixels, or fraction of the radius)."""


@dataclass(frozen=True)
class BallOutline:
    """The fitted outline in pixels (pixel centres at +0.5), with the edge points it came from."""

    centre_px: tuple[float, float]
    axes_px: tuple[float, float]
    angle_deg: float
    edge_px: np.ndarray
    rms_px: float
    coverage: float

    @property
    def radius_px(self) -> float:
        """The mean radius √(ab): the circle's radius on the axis."""
        return float(np.sqrt(self.axes_px[0] * self.axes_px[1]))

    def geometry(self, intrinsics: Intrinsics, radius_m: float = 1.0) -> BallGeometry:
        return BallGeometry.from_silhouette(self.edge_px, intrinsics, radius_m)

    def to_dict(self) -> dict:
        return {
            "centre_px": [round(v, 4) for v in self.centre_px],
            "radius_px": round(self.radius_px, 4),
            "ellipse_axes_px": [round(v, 4) for v in self.axes_px],
            "ellipse_angle_deg": round(self.angle_deg, 3),
            "rms_px": round(self.rms_px, 4),
            "coverage": round(self.coverage, 4),
            "edge_points": len(self.edge_px),
        }


def find_ball(image: np.ndarray, *, max_code: int | None = None) -> BallOutline:
    """The mirror ball's outline in an RGB or grey image (HDR float or integer codes).

    ``max_code`` marks clipped pixels in integer images (default: the dtype's maximum);
    float images are taken as unclipped radiance.
    """
    lum, clipped = _luminance(image, max_code)
    scale = min(1.0, COARSE_SIZE / max(lum.shape))
    small = _Pyramid.level(lum, clipped, scale)
    refined = [_refine(small, cx, cy, r, coarse=True) for cx, cy, r in _candidates(small.log)]
    found = [(outline, score) for outline, score in refined if outline is not None and _tight(outline)]
    if not found:
        raise StationError("could not find a mirror ball's outline in the image")
    # Inside the ball the environment's own circles (a horizon, a lamp's ring) can be as
    # sharp as the rim, but nothing outside the rim is the ball: of the outlines nearly as
    # good as the best, the largest wins, and of its near copies the best scored.
    best_score = max(score for _, score in found)
    good = [(outline, score) for outline, score in found if score >= 0.5 * best_score]
    largest, _ = max(good, key=lambda pair: pair[0].radius_px)
    chosen = max((pair for pair in good if _same_circle(pair[0], largest)), key=lambda pair: pair[1])[0]
    if scale == 1.0:
        return chosen
    full = _Pyramid.level(lum, clipped, 1.0)
    (cx, cy), (a, b) = chosen.centre_px, chosen.axes_px
    outline, _ = _refine(full, cx / scale, cy / scale, np.sqrt(a * b) / scale, coarse=False)
    if outline is None or not _tight(outline):
        raise StationError("the mirror ball's outline did not hold at full resolution")
    return outline


def _tight(outline: BallOutline) -> bool:
    return outline.rms_px <= max(MAX_RMS_PX, MAX_RMS_FRACTION * outline.radius_px)


def _same_circle(a: BallOutline, b: BallOutline) -> bool:
    tolerance = max(2.0, 0.01 * b.radius_px)
    apart = np.hypot(a.centre_px[0] - b.centre_px[0], a.centre_px[1] - b.centre_px[1])
    return bool(apart < tolerance and abs(a.radius_px - b.radius_px) < tolerance)


@dataclass(frozen=True)
class _Pyramid:
    """One resolution of the image: smoothed log and linear luminance and the clipped mask."""

    log: np.ndarray
    linear: np.ndarray
    clipped: np.ndarray

    @classmethod
    def level(cls, lum: np.ndarray, clipped: np.ndarray, scale: float) -> _Pyramid:
        if scale < 1.0:
            lum = cv2.resize(lum, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            clipped = cv2.resize(clipped.astype(np.uint8), lum.shape[::-1], interpolation=cv2.INTER_AREA) > 0
        sigma = max(1.0, min(lum.shape) / 1000.0)
        log = np.log(lum + max(float(np.percentile(lum, 99)) * 1e-3, 1e-12))
        return cls(cv2.GaussianBlur(log, (0, 0), sigma), cv2.GaussianBlur(lum, (0, 0), sigma), clipped)


def _luminance(image: np.ndarray, max_code: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Linear luminance (float32, 1 = the largest code) and the mask of clipped pixels, grown by 2."""
    values = np.asarray(image)
    if values.ndim == 2:
        values = values[..., None]
    if values.ndim != 3 or values.shape[2] not in (1, 3) or min(values.shape[:2]) < 16:
        raise StationError(f"a probe image must be at least 16×16 grey or RGB, not {values.shape}")
    if np.issubdtype(values.dtype, np.integer):
        top = np.iinfo(values.dtype).max if max_code is None else max_code
        clipped = np.any(values >= top, axis=2)
        scaled = values.astype(np.float32) / top
    else:
        scaled = values.astype(np.float32)
        if not np.all(np.isfinite(scaled)):
            raise StationError("the probe image holds NaN or inf")
        clipped = np.zeros(scaled.shape[:2], bool)
    lum = scaled[..., 0] if scaled.shape[2] == 1 else scaled @ LUMINANCE32
    clipped = cv2.dilate(clipped.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    return np.maximum(lum, 0.0).astype(np.float32), clipped


def _candidates(grey: np.ndarray, count: int = 4) -> list[tuple[float, float, float]]:
    """Up to ``count`` Hough circles (cx, cy, r), and the circular edges concentric with each."""
    lo, hi = np.percentile(grey, [1, 99])
    codes = np.clip((grey - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    codes = cv2.GaussianBlur(codes, (0, 0), 1.5)
    side = min(grey.shape)
    circles = cv2.HoughCircles(
        codes,
        cv2.HOUGH_GRADIENT,
        dp=1.0,
        minDist=side / 8,
        param1=60,
        param2=20,
        minRadius=int(side * 0.08),
        maxRadius=int(max(grey.shape) * 0.6),
    )
    if circles is None:
        return []
    found = []
    for x, y, r in circles[0][:count]:
        found += [(x, y, radius) for radius in {r, *_concentric_radii(codes, x, y, side * 0.08)}]
    # OpenCV's pixel centres are integers; ours sit at +0.5.
    return [(x + 0.5, y + 0.5, r) for x, y, r in found]


def _concentric_radii(codes: np.ndarray, cx: float, cy: float, min_radius: float) -> list[float]:
    """Radii of circular edges around (cx, cy): peaks of the mean radial slope over 180 rays.

    The Hough transform keeps one circle per centre, and the strongest circle around the
    ball's centre is not always its rim.
    """
    height, width = codes.shape
    reach = float(np.hypot(max(cx, width - cx), max(cy, height - cy)))
    radii = np.arange(min_radius, reach, 1.0)
    angles = np.arange(180) * (2 * np.pi / 180)
    xs = cx + radii[None, :] * np.cos(angles)[:, None]
    ys = cy + radii[None, :] * np.sin(angles)[:, None]
    profile = cv2.remap(
        codes.astype(np.float32), xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR
    )
    inside = (xs >= 0) & (xs <= width - 1) & (ys >= 0) & (ys <= height - 1)
    slope = np.where(inside, np.abs(np.gradient(profile, axis=1)), 0.0)
    coherence = slope.sum(axis=0) / np.maximum(inside.sum(axis=0), 1) * (inside.mean(axis=0) >= 0.5)
    peaks = [
        k
        for k in range(3, len(radii) - 3)
        if coherence[k] == coherence[k - 3 : k + 4].max() and coherence[k] >= 0.5 * coherence.max()
    ]
    strongest = sorted(peaks, key=lambda k: -coherence[k])[:3]
    return [float(radii[k]) for k in strongest]


def _refine(
    level: _Pyramid, cx: float, cy: float, r: float, *, coarse: bool
) -> tuple[BallOutline | None, float]:
    """Fit the outline near the circle (cx, cy, r) with narrowing search bands.

    The coarse pass starts with a wide band and three steps per ray, of which RANSAC finds
    the consistent circle; later passes keep the steepest step within a few pixels.
    """
    ellipse = ((cx, cy), (r, r), 0.0)
    rays = int(np.clip(2 * np.pi * r / 4, 90, 720))
    angles = np.arange(rays) * (2 * np.pi / rays)
    bands = (max(0.2 * r, 8.0), 4.0, 2.0, 2.0) if coarse else (4.0, 2.5, 2.0)
    outline = None
    score = 0.0
    for k, band in enumerate(bands):
        peaks = 3 if coarse and k == 0 else 1
        points, strength, ray = _edge_points(level, ellipse, angles, band, peaks)
        if len(np.unique(ray)) < MIN_COVERAGE * rays:
            return None, 0.0
        keep = _ransac_circle(points, tolerance=1.0) if peaks > 1 else _robust_inliers(points, ellipse)
        covered = len(np.unique(ray[keep]))
        if covered < max(MIN_COVERAGE * rays, 6):
            return None, 0.0
        fitted = _ellipse_or_circle(points[keep])
        if fitted is None:
            return None, 0.0
        ellipse = fitted
        residual = _radial_residual(points[keep], ellipse)
        score = covered / rays * float(np.median(strength[keep]))
        outline = BallOutline(
            centre_px=(float(ellipse[0][0]), float(ellipse[0][1])),
            axes_px=(float(ellipse[1][0]), float(ellipse[1][1])),
            angle_deg=float(ellipse[2]),
            edge_px=points[keep],
            rms_px=float(np.sqrt(np.mean(residual**2))),
            coverage=covered / rays,
        )
    return outline, score


def _ransac_circle(points: np.ndarray, tolerance: float, tries: int = 400) -> np.ndarray:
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


def _ellipse_radius(ellipse, angles: np.ndarray) -> np.ndarray:
    """Distance from the ellipse's centre to its edge along each image angle."""
    _, (a, b), theta = ellipse
    t = angles - np.radians(theta)
    return a * b / np.sqrt((b * np.cos(t)) ** 2 + (a * np.sin(t)) ** 2)


def _radial_residual(points: np.ndarray, ellipse) -> np.ndarray:
    (ex, ey), _, _ = ellipse
    dx, dy = points[:, 0] - ex, points[:, 1] - ey
    return np.hypot(dx, dy) - _ellipse_radius(ellipse, np.arctan2(dy, dx))


def _edge_points(
    level: _Pyramid, ellipse, angles: np.ndarray, half_band_px: float, peaks: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``peaks`` steepest radial steps within ±half_band_px of the outline along each ray.

    Returns the points (sub-pixel), their step sizes and the index of their ray. A step is
    found on log luminance (its size does not depend on the brightness) and placed on
    linear luminance: a blurred step is steepest at its edge in linear terms, whereas its
    log is steepest on the dark side (a quarter-pixel bias measured here).
    """
    (ex, ey), _, _ = ellipse
    height, width = level.clipped.shape
    rho = _ellipse_radius(ellipse, angles)
    step = 0.5
    offsets = np.arange(-half_band_px, half_band_px + step, step)
    radii = rho[:, None] + offsets[None, :]
    xs = ex + radii * np.cos(angles)[:, None]
    ys = ey + radii * np.sin(angles)[:, None]
    map_x, map_y = (xs - 0.5).astype(np.float32), (ys - 0.5).astype(np.float32)
    log_profile, profile = (
        cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        for image in (level.log, level.linear)
    )
    # Samples off the image or on clipped pixels, and 2 samples around them, hold no edge.
    outside = ~((xs >= 1) & (xs <= width - 1) & (ys >= 1) & (ys <= height - 1))
    hot = cv2.remap(level.clipped.astype(np.uint8), map_x, map_y, cv2.INTER_NEAREST)
    bad = cv2.dilate((outside | (hot > 0)).astype(np.uint8), np.ones((1, 5), np.uint8)).astype(bool)
    bad[:, :2] = bad[:, -2:] = True
    log_slope = np.where(bad, 0.0, np.abs(np.gradient(log_profile, step, axis=1)))
    local_max = log_slope >= np.maximum(np.roll(log_slope, 1, axis=1), np.roll(log_slope, -1, axis=1))
    ranked = np.argsort(-np.where(local_max, log_slope, 0.0), axis=1)[:, :peaks]
    ray, first = np.repeat(np.arange(len(angles)), peaks), ranked.reshape(-1)
    strength = log_slope[ray, first]
    keep = strength > 0
    ray, first, strength = ray[keep], first[keep], strength[keep]
    linear_slope = np.where(bad, 0.0, np.abs(np.gradient(profile, step, axis=1)))
    window = np.clip(first[:, None] + np.arange(-4, 5)[None, :], 1, len(offsets) - 2)
    peak = window[np.arange(len(ray)), np.argmax(linear_slope[ray[:, None], window], axis=1)]
    left, centre, right = (linear_slope[ray, peak + k] for k in (-1, 0, 1))
    curvature = left - 2 * centre + right
    shift = np.where(curvature < 0, 0.5 * (left - right) / np.where(curvature < 0, curvature, -1.0), 0.0)
    radius = rho[ray] + offsets[0] + (peak + np.clip(shift, -0.5, 0.5)) * step
    points = np.stack([ex + radius * np.cos(angles[ray]), ey + radius * np.sin(angles[ray])], axis=1)
    return points, strength, ray


def _robust_inliers(points: np.ndarray, ellipse) -> np.ndarray:
    """Points within 3 robust σ (and at least half a pixel) of the ellipse fitted to them."""
    keep = np.ones(len(points), bool)
    model = ellipse
    for _ in range(4):
        if keep.sum() < 6:
            break
        model = _ellipse_or_circle(points[keep]) or model
        residual = np.abs(_radial_residual(points, model))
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


def _ellipse_or_circle(points: np.ndarray):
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
