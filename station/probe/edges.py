"""Edges of the ball's outline in a probe image: luminance pyramids and radial step search.

Profiles are sampled along rays from the centre of the current outline (an ellipse
``((cx, cy), (a, b), angle°)``) with cv2.remap, in OpenCV's pixel convention (the centre of
pixel (i, j) at (i, j)).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from station.core.colour import LUMINANCE32
from station.core.errors import StationError
from station.probe.conics import ellipse_radius

__all__ = ["MIN_RIM_STEP", "Pyramid", "edge_points", "luminance", "outer_steps"]

MIN_RIM_STEP = 0.03
"""A rim outside a brighter reflected ring steps by at least this fraction of the ring's slope."""


@dataclass(frozen=True)
class Pyramid:
    """One resolution of the image: smoothed log and linear luminance and the clipped mask."""

    log: np.ndarray
    linear: np.ndarray
    clipped: np.ndarray

    @classmethod
    def level(cls, lum: np.ndarray, clipped: np.ndarray, scale: float) -> Pyramid:
        if scale < 1.0:
            lum = cv2.resize(lum, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            clipped = cv2.resize(clipped.astype(np.uint8), lum.shape[::-1], interpolation=cv2.INTER_AREA) > 0
        sigma = max(1.0, min(lum.shape) / 1000.0)
        log = np.log(lum + max(float(np.percentile(lum, 99)) * 1e-3, 1e-12))
        return cls(cv2.GaussianBlur(log, (0, 0), sigma), cv2.GaussianBlur(lum, (0, 0), sigma), clipped)


def luminance(image: np.ndarray, max_code: int | None) -> tuple[np.ndarray, np.ndarray]:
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


def edge_points(
    level: Pyramid, ellipse, angles: np.ndarray, half_band_px: float, peaks: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``peaks`` steepest radial steps within ±half_band_px of the outline along each ray.

    Returns the points (sub-pixel), their step sizes and the index of their ray. A step is
    found on log luminance (its size does not depend on the brightness) and placed on
    linear luminance: a blurred step is steepest at its edge in linear terms, whereas its
    log is steepest on the dark side (a quarter-pixel bias measured here).
    """
    (ex, ey), _, _ = ellipse
    height, width = level.clipped.shape
    rho = ellipse_radius(ellipse, angles)
    step = 0.5
    offsets = np.arange(-half_band_px, half_band_px + step, step)
    radii = rho[:, None] + offsets[None, :]
    xs = ex + radii * np.cos(angles)[:, None]
    ys = ey + radii * np.sin(angles)[:, None]
    map_x, map_y = xs.astype(np.float32), ys.astype(np.float32)
    log_profile, profile = (
        cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        for image in (level.log, level.linear)
    )
    # Samples off the image or on clipped pixels, and 2 samples around them, hold no edge.
    outside = ~((xs >= 0.5) & (xs <= width - 1.5) & (ys >= 0.5) & (ys <= height - 1.5))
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


def outer_steps(level: Pyramid, ellipse, reach_px: float, rays: int = 720) -> list[float]:
    """Offsets (pixels, outermost first) up to ``reach_px`` outside the outline where a step that
    darkens inwards runs consistently all around it.

    A mirror ball returns only its reflectance of the light it reflects, and at its rim it
    reflects what is seen just beside it, so the rim darkens inwards on every ray, however
    little; texture's slopes average out over the rays. A step counts where the mean signed
    log slope over the fully visible rays is a local maximum that stands ten standard errors
    above zero, a fifth above the valley between it and the outline, and above
    :data:`MIN_RIM_STEP` of the outline's own slope.
    """
    (ex, ey), _, _ = ellipse
    height, width = level.clipped.shape
    angles = np.arange(rays) * (2 * np.pi / rays)
    step = 0.5
    offsets = np.arange(-1.0, reach_px + step, step)
    radii = ellipse_radius(ellipse, angles)[:, None] + offsets[None, :]
    xs = (ex + radii * np.cos(angles)[:, None]).astype(np.float32)
    ys = (ey + radii * np.sin(angles)[:, None]).astype(np.float32)
    hot = cv2.remap(level.clipped.astype(np.uint8), xs, ys, cv2.INTER_NEAREST)
    usable = ~np.any((xs < 0.5) | (xs > width - 1.5) | (ys < 0.5) | (ys > height - 1.5) | (hot > 0), axis=1)
    if usable.sum() < 0.4 * rays:
        return []
    profile = cv2.remap(level.log, xs[usable], ys[usable], cv2.INTER_LINEAR)
    slope = np.gradient(profile, step, axis=1)
    mean = slope.mean(axis=0)
    error = slope.std(axis=0) / np.sqrt(len(slope)) + 1e-12
    at_outline = float(mean[np.abs(offsets) <= 1.0].max())
    found = []
    for k in range(len(offsets) - 2, 0, -1):
        valley = float(mean[(offsets > 0) & (offsets < offsets[k])].min(initial=mean[k]))
        if (
            offsets[k] >= 2.5
            and mean[k] >= max(mean[k - 1], mean[k + 1])
            and mean[k] > max(10.0 * error[k], MIN_RIM_STEP * at_outline, 1.2 * valley)
        ):
            found.append(float(offsets[k]))
    return found
