"""Find the mirror ball's outline in a probe photo, to a fraction of a pixel.

A pinhole camera sees a sphere's outline as an ellipse (a circle on the optical axis).
The fit runs on log luminance, so the step that the ball's reflectance (< 1 for a real
chrome ball) makes at the rim has the same size in bright and dark surroundings:

1. coarse: Hough circle candidates on a copy at most 512 pixels wide;
2. fine, per candidate: the radial log-luminance profile along several hundred rays is
   searched for its steepest step within a band around the current outline, to a tenth
   of a pixel (a parabola through the peak); a robust fit (circle first, then an
   ellipse) keeps the points within 3 robust σ of the model, and the band narrows;
3. of the candidates that are not texture (an edge score at least :data:`WEAK_EDGE` of the
   best), the outermost wins: near its rim a mirror ball reflects what lies just behind it,
   so the rim may step little while a ring it reflects just inside steps a lot, but nothing
   the ball shows lies outside its rim;
4. at full resolution, a weaker step that runs consistently all around just outside the
   chosen outline (:func:`~station.probe.edges.outer_steps`) is the rim, where the outline
   was such a ring;
5. other concentric outlines within :data:`RIVAL_RANGE` of the radius make the fit say it is
   not confident, with a warning: a small rms cannot tell a rim from a reflected ring.

A prior on the radius (:func:`radius_prior_px`, from the ball's size and distance and the
lens) keeps the chosen outline within it; rivals outside it still lower the confidence.
On the fake's rim decoys (``band:FROM,TO``, ``station bench ball``) the rim is recovered where the
ring lies 5 px or more inside a 180-px rim; nearer, or with no step at the rim, the fit
lands on the ring and says it is not confident.

Rays that leave the image (a ball cut by the frame) or touch clipped pixels (a saturated
rim) are not used, so the outline is fitted from the rest of the arc. With intrinsics,
:meth:`BallOutline.geometry` turns the edge points into the ball's silhouette cone and
so d/R (see :meth:`station.core.mirrorball.BallGeometry.from_silhouette`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry
from station.probe.conics import (
    ellipse_or_circle,
    radial_residual,
    ransac_circle,
    robust_inliers,
)
from station.probe.edges import Pyramid, edge_points, luminance, outer_steps

__all__ = ["FORMAT", "VERSION", "BallOutline", "find_ball", "radius_prior_px"]

FORMAT = "station-ball"
VERSION = 1
"""``ball.json`` (``station ball --out``): a versioned file (:mod:`station.core.formats`) holding
:meth:`BallOutline.to_dict`, the image, the pixel convention and, with a lens, the geometry."""

COARSE_SIZE = 512
MIN_COVERAGE = 0.4
"""Fewer inlier rays than this fraction of the outline is not a ball."""
MAX_RMS_PX, MAX_RMS_FRACTION = 0.75, 0.003
"""A rim scatters its edge points by less than this (pixels, or fraction of the radius)."""
WEAK_EDGE = 0.08
"""Outlines whose edge score is below this fraction of the best are not a rim but texture."""
FINE_BANDS = (4.0, 2.5, 2.0)
"""Search bands (± pixels) of the full-resolution refinement."""
RIVAL_RANGE = (0.8, 1.25)
"""Concentric outlines within this ratio of the chosen radius compete with it: a ring the
ball reflects just inside its rim, or a mount's lip just outside."""


@dataclass(frozen=True)
class BallOutline:
    """The fitted outline in pixels, with the edge points it came from.

    Pixel coordinates follow OpenCV: the centre of pixel (column i, row j) is at x = i, y = j,
    as in ``--ball``, ``ball.json`` and ``cv2.HoughCircles``. ``confident`` is False, with a
    sentence in ``warnings``, when another concentric outline near the rim fitted as well: a
    small rms does not tell the rim from a ring that the ball reflects just inside it.
    """

    centre_px: tuple[float, float]
    axes_px: tuple[float, float]
    angle_deg: float
    edge_px: np.ndarray
    rms_px: float
    coverage: float
    confident: bool = True
    warnings: tuple[str, ...] = ()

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
            "confident": self.confident,
            "warnings": list(self.warnings),
        }


def radius_prior_px(
    intrinsics: Intrinsics, radius_m: float, distance_m: float, tolerance: float = 0.05
) -> tuple[float, float]:
    """The range of outline radii (pixels) that a ball of ``radius_m`` at about ``distance_m`` from
    a camera with these intrinsics can have: f·tan(asin(R/d)), ± ``tolerance``."""
    if not (np.isfinite([radius_m, distance_m]).all() and 0 < radius_m < distance_m):
        raise StationError(f"a ball of radius {radius_m} m at {distance_m} m needs 0 < radius < distance")
    radius = 0.5 * (intrinsics.fx + intrinsics.fy) * np.tan(np.arcsin(radius_m / distance_m))
    return float(radius * (1 - tolerance)), float(radius * (1 + tolerance))


def find_ball(
    image: np.ndarray, *, max_code: int | None = None, radius_px: tuple[float, float] | None = None
) -> BallOutline:
    """The mirror ball's outline in an RGB or grey image (HDR float or integer codes).

    ``max_code`` marks clipped pixels in integer images (default: the dtype's maximum);
    float images are taken as unclipped radiance. ``radius_px`` (low, high), for example from
    :func:`radius_prior_px`, limits the outline's radius.
    """
    lum, clipped = luminance(image, max_code)
    scale = min(1.0, COARSE_SIZE / max(lum.shape))
    small = Pyramid.level(lum, clipped, scale)
    prior = None if radius_px is None else (radius_px[0] * scale, radius_px[1] * scale)
    refined = [
        _refine(small, ((cx, cy), (r, r), 0.0), (max(0.2 * r, 8.0), 4.0, 2.0, 2.0), first_peaks=3)
        for cx, cy, r in _candidates(small.log, prior)
    ]
    tight = [(o, score) for o, score in refined if o is not None and _tight(o)]
    found = [(o, score) for o, score in tight if _allowed(o, prior)]
    if not found:
        within = "" if radius_px is None else f" with a radius of {radius_px[0]:.0f}–{radius_px[1]:.0f} px"
        raise StationError(f"could not find a mirror ball's outline{within} in the image")
    chosen, rivals = _pick(found, tight)
    level = small
    if scale < 1.0:
        level = Pyramid.level(lum, clipped, 1.0)
        (cx, cy), (a, b) = chosen.centre_px, chosen.axes_px
        start = ((cx / scale, cy / scale), (a / scale, b / scale), chosen.angle_deg)
        fine, _ = _refine(level, start, FINE_BANDS)
        if fine is None or not _tight(fine):
            raise StationError("the mirror ball's outline did not hold at full resolution")
        chosen = fine
    rivals = [r / scale for r in rivals]
    outer = _outer_rim(level, chosen)
    if outer is not None and _allowed(outer, radius_px):
        rivals.append(chosen.radius_px)
        chosen = outer
    if not rivals:
        return chosen
    others = ", ".join(f"{r:.1f}" for r in sorted(rivals))
    warning = (
        f"low confidence: concentric outlines of radius {others} px fit nearly as well as the chosen "
        f"{chosen.radius_px:.1f} px (the outermost); check the overlay, or give the ball's size and distance"
    )
    return replace(chosen, confident=False, warnings=(warning,))


def _outer_rim(level: Pyramid, outline: BallOutline) -> BallOutline | None:
    """A weaker but consistent outline just outside ``outline`` (see :func:`outer_steps`): the
    rim, where ``outline`` is a ring that the ball reflects just inside it."""
    (cx, cy), (a, b) = outline.centre_px, outline.axes_px
    ellipse = ((cx, cy), (a, b), outline.angle_deg)
    for offset in outer_steps(level, ellipse, max(6.0, 0.06 * outline.radius_px)):
        found, _ = _refine(level, ((cx, cy), (a + offset, b + offset), outline.angle_deg), (2.5, 2.0, 2.0))
        grown = found is not None and found.radius_px > outline.radius_px + 1.5
        if grown and found is not None and _tight(found) and _concentric(found, outline):
            return found
    return None


def _allowed(outline: BallOutline, prior: tuple[float, float] | None) -> bool:
    return prior is None or prior[0] <= outline.radius_px <= prior[1]


def _pick(
    found: list[tuple[BallOutline, float]], tight: list[tuple[BallOutline, float]]
) -> tuple[BallOutline, list[float]]:
    """The outermost of the ``found`` outlines that is not texture, and the radii of its
    concentric rivals among all ``tight`` ones (a radius prior does not make a rival go away).

    Near its rim a mirror ball reflects what lies just behind it, so the rim can step little
    while a reflected ring just inside it steps a lot: the strongest edge is not the rim, but
    nothing the ball shows lies outside it. Of near copies of the outermost, the best scored
    is kept.
    """
    best_score = max(score for _, score in tight)
    rims = [(outline, score) for outline, score in found if score >= WEAK_EDGE * best_score]
    if not rims:
        rims = [max(found, key=lambda pair: pair[1])]
    outermost, _ = max(rims, key=lambda pair: pair[0].radius_px)
    chosen = max((pair for pair in rims if _same_circle(pair[0], outermost)), key=lambda pair: pair[1])[0]
    rivals: list[float] = []
    for outline, score in tight:
        if score < WEAK_EDGE * best_score:
            continue
        ratio = outline.radius_px / chosen.radius_px
        near = RIVAL_RANGE[0] <= ratio <= RIVAL_RANGE[1] and _concentric(outline, chosen)
        if (
            near
            and not _same_circle(outline, chosen)
            and not any(abs(outline.radius_px - r) < 1 for r in rivals)
        ):
            rivals.append(outline.radius_px)
    return chosen, rivals


def _tight(outline: BallOutline) -> bool:
    return outline.rms_px <= max(MAX_RMS_PX, MAX_RMS_FRACTION * outline.radius_px)


def _concentric(a: BallOutline, b: BallOutline) -> bool:
    apart = np.hypot(a.centre_px[0] - b.centre_px[0], a.centre_px[1] - b.centre_px[1])
    return bool(apart < max(2.0, 0.03 * b.radius_px))


def _same_circle(a: BallOutline, b: BallOutline) -> bool:
    tolerance = max(1.0, 0.005 * b.radius_px)
    apart = np.hypot(a.centre_px[0] - b.centre_px[0], a.centre_px[1] - b.centre_px[1])
    return bool(apart < tolerance and abs(a.radius_px - b.radius_px) < tolerance)


def _candidates(
    grey: np.ndarray, prior: tuple[float, float] | None, count: int = 4
) -> list[tuple[float, float, float]]:
    """Up to ``count`` Hough circles (cx, cy, r), and the circular edges concentric with each,
    within the ``prior`` range of radii where one is given."""
    lo, hi = np.percentile(grey, [1, 99])
    codes = np.clip((grey - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    codes = cv2.GaussianBlur(codes, (0, 0), 1.5)
    side = min(grey.shape)
    low, high = prior or (side * 0.08, max(grey.shape) * 0.6)
    circles = cv2.HoughCircles(
        codes,
        cv2.HOUGH_GRADIENT,
        dp=1.0,
        minDist=side / 8,
        param1=60,
        param2=20,
        minRadius=int(low),
        maxRadius=int(np.ceil(high)),
    )
    if circles is None:
        return []
    found = []
    for rank, (x, y, r) in enumerate(circles[0][:count]):
        radii: list[float] = []
        for radius in sorted(
            {float(r), *_concentric_radii(codes, x, y, low, high, outermost=2 if rank == 0 else 0)}
        ):
            if not radii or radius - radii[-1] > 2.0:  # nearer than that, refining finds the same edge
                radii.append(radius)
        found += [(float(x), float(y), radius) for radius in radii]
    return found


def _concentric_radii(
    codes: np.ndarray, cx: float, cy: float, low: float, high: float, outermost: int
) -> list[float]:
    """Radii of circular edges around (cx, cy): peaks of the mean radial slope over 180 rays.

    The Hough transform keeps one circle per centre, and the strongest circle around the
    ball's centre is not always its rim: the three strongest peaks are kept, and the
    ``outermost`` of those at least :data:`WEAK_EDGE` of the strongest (the rim can step little).
    """
    height, width = codes.shape
    reach = float(np.hypot(max(cx, width - cx), max(cy, height - cy)))
    radii = np.arange(low, min(reach, high + 4.0), 1.0)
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
        if coherence[k] == coherence[k - 3 : k + 4].max() and coherence[k] >= WEAK_EDGE * coherence.max()
    ]
    strongest = sorted(peaks, key=lambda k: -coherence[k])[:3]
    return [float(radii[k]) for k in {*strongest, *peaks[len(peaks) - outermost :]}]


def _refine(
    level: Pyramid, ellipse, bands: tuple[float, ...], first_peaks: int = 1
) -> tuple[BallOutline | None, float]:
    """Fit the outline near ``ellipse`` with the narrowing search bands (± pixels).

    The coarse pass starts with a wide band and three steps per ray, of which RANSAC finds
    the consistent circle; later passes keep the steepest step within a few pixels.
    """
    r = float(np.sqrt(ellipse[1][0] * ellipse[1][1]))
    rays = int(np.clip(2 * np.pi * r / 4, 90, 720))
    angles = np.arange(rays) * (2 * np.pi / rays)
    outline = None
    score = 0.0
    for k, band in enumerate(bands):
        peaks = first_peaks if k == 0 else 1
        points, strength, ray = edge_points(level, ellipse, angles, band, peaks)
        if len(np.unique(ray)) < MIN_COVERAGE * rays:
            return None, 0.0
        keep = ransac_circle(points, tolerance=1.0) if peaks > 1 else robust_inliers(points, ellipse)
        covered = len(np.unique(ray[keep]))
        if covered < max(MIN_COVERAGE * rays, 6):
            return None, 0.0
        fitted = ellipse_or_circle(points[keep])
        if fitted is None:
            return None, 0.0
        ellipse = fitted
        residual = radial_residual(points[keep], ellipse)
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
