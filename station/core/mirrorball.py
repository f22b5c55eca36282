"""Exact mirror-ball geometry for a pinhole camera at finite distance.

A ray from the camera centre (the origin) hits the ball (centre ``centre_m``, radius
``radius_m``) and reflects; the reflected direction is the world direction whose
light reaches that pixel. The orthographic formula ignores the finite distance and
misplaces directions by up to asin(R/d) (DESIGN.md), so it is not used anywhere.

Directions within asin(R/d) of the camera-to-ball axis lie behind the ball: the
blind cone, which no pixel sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.frames import Intrinsics

__all__ = ["BallGeometry", "ball_points_for_directions", "check_ball_in_image", "reflect_view_rays"]


def check_ball_in_image(cx_px: float, cy_px: float, radius_px: float, intrinsics: Intrinsics) -> None:
    """Refuse a ball's outline (centre and radius in pixels, OpenCV's convention) that the image
    cannot show: its centre must lie inside the image and its radius be positive and at most half
    the image's diagonal (beyond that its rim could not be anywhere in the frame). A ball outside
    the image, or one larger than it, unwrapped into an all-zero map with exit 0; a ball cut by
    the frame, or a probe cropped to the ball, is still a ball, so its rim may leave the frame."""
    w, h = intrinsics.width, intrinsics.height
    if not (np.isfinite(radius_px) and radius_px > 0):
        raise StationError(f"the ball's radius {radius_px:g} px must be positive and finite")
    if not (np.isfinite(cx_px) and np.isfinite(cy_px)):
        raise StationError(f"the ball's centre ({cx_px:g}, {cy_px:g}) px must be finite")
    if not (-0.5 <= cx_px <= w - 0.5 and -0.5 <= cy_px <= h - 0.5):
        raise StationError(f"the ball's centre ({cx_px:g}, {cy_px:g}) px lies outside the {w}×{h} image")
    if radius_px > 0.5 * np.hypot(w, h):
        raise StationError(
            f"a ball of radius {radius_px:g} px is larger than the {w}×{h} image "
            f"(at most half its diagonal, {0.5 * np.hypot(w, h):.1f} px)"
        )


@dataclass(frozen=True)
class BallGeometry:
    """A mirror ball in the camera frame: centre in metres (z < 0) and radius in metres."""

    centre_m: tuple[float, float, float]
    radius_m: float

    def __post_init__(self) -> None:
        if not np.all(np.isfinite(self.centre_m)):
            raise StationError(f"ball centre {self.centre_m} m must be finite")
        distance = float(np.linalg.norm(self.centre_m))
        if not (np.isfinite(self.radius_m) and self.radius_m > 0):
            raise StationError(f"ball radius {self.radius_m} m must be positive and finite")
        if not distance > self.radius_m:
            raise StationError(
                f"ball centre at {distance:.4g} m must be farther than its radius {self.radius_m} m"
            )
        if self.centre_m[2] >= 0:
            raise StationError(f"ball centre {self.centre_m} must lie in front of the camera (z < 0)")

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.centre_m))

    @property
    def axis(self) -> np.ndarray:
        """Unit direction from the camera to the ball centre."""
        return np.asarray(self.centre_m, dtype=np.float64) / self.distance_m

    @property
    def blind_cone_half_angle_rad(self) -> float:
        return float(np.arcsin(self.radius_m / self.distance_m))

    @classmethod
    def from_image_circle(
        cls, cx_px: float, cy_px: float, radius_px: float, intrinsics: Intrinsics, radius_m: float = 1.0
    ) -> BallGeometry:
        """The ball whose outline is the circle (cx, cy, r) in the image of a pinhole camera.

        Pixel coordinates follow OpenCV, as everywhere (:class:`~station.core.frames.Intrinsics`):
        the centre of pixel (i, j) is at (i, j), so a circle from ``cv2.HoughCircles`` is used as is.

        The outline is the silhouette cone of half-angle α with sin α = R/d, so d/R follows
        from the outline alone (no distance measured on site). α is the angle between the
        rays through the circle's centre and through its edge; this is exact on the optical
        axis, and off axis the outline is a slight ellipse whose mean radius this takes.
        """
        check_ball_in_image(cx_px, cy_px, radius_px, intrinsics)
        centre_ray = _pixel_ray(cx_px, cy_px, intrinsics)
        edges = [
            (cx_px + radius_px, cy_px),
            (cx_px - radius_px, cy_px),
            (cx_px, cy_px + radius_px),
            (cx_px, cy_px - radius_px),
        ]
        alpha = float(
            np.mean([np.arccos(np.clip(centre_ray @ _pixel_ray(x, y, intrinsics), -1, 1)) for x, y in edges])
        )
        if not 0 < alpha < np.pi / 2:
            raise StationError(f"a circle of {radius_px} px does not fit a ball in front of this camera")
        distance = radius_m / np.sin(alpha)
        return cls(_triple(distance * centre_ray), radius_m)

    @classmethod
    def from_silhouette(
        cls, edge_px: np.ndarray, intrinsics: Intrinsics, radius_m: float = 1.0
    ) -> BallGeometry:
        """The ball whose silhouette passes through the outline points (M, 2), on or off axis.

        Every ray r through the outline makes the angle α with the axis a: r · a = cos α.
        With w = a / cos α that is r · w = 1, linear in w, so least squares gives the cone
        and then d = R / sin α. Exact for any position in the image (the outline is an
        ellipse off axis).
        """
        points = np.asarray(edge_px, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3:
            raise StationError("the ball's outline needs at least three edge points")
        rays = np.stack([_pixel_ray(x, y, intrinsics) for x, y in points])
        w, *_ = np.linalg.lstsq(rays, np.ones(len(rays)), rcond=None)
        cos_alpha = 1.0 / float(np.linalg.norm(w))
        if not 0 < cos_alpha < 1:
            raise StationError("the outline does not fit a ball in front of this camera")
        axis = w * cos_alpha
        distance = radius_m / np.sqrt(1.0 - cos_alpha**2)
        ball = cls(_triple(distance * axis), radius_m)
        ball.check_in_image(intrinsics)  # as a ball given by hand or in calib.json is checked
        return ball

    def check_in_image(self, intrinsics: Intrinsics) -> None:
        """Refuse this ball with a lens whose image cannot show it (:func:`check_ball_in_image`,
        on the outline's mean centre and radius)."""
        outline = self.outline_px(intrinsics)
        centre = outline.mean(axis=0)
        radius = float(np.linalg.norm(outline - centre, axis=1).mean())
        check_ball_in_image(float(centre[0]), float(centre[1]), radius, intrinsics)

    def outline_px(self, intrinsics: Intrinsics, count: int = 360) -> np.ndarray:
        """Points (count, 2) on the ball's outline in the image (OpenCV's pixel convention): its
        silhouette cone projected."""
        a = self.axis
        u = _any_perpendicular(a)
        v = np.cross(a, u)
        t = np.arange(count) * (2 * np.pi / count)
        alpha = self.blind_cone_half_angle_rad
        rays = np.cos(alpha) * a + np.sin(alpha) * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)
        return intrinsics.project(rays)

    def to_dict(self) -> dict:
        return {"centre_m": list(self.centre_m), "radius_m": self.radius_m}

    @classmethod
    def from_dict(cls, data: dict) -> BallGeometry:
        try:
            centre = [float(c) for c in data["centre_m"]]
            radius = float(data["radius_m"])
        except (KeyError, TypeError, ValueError) as exc:
            raise StationError(f"ball geometry {data!r} needs centre_m [x, y, z] and radius_m") from exc
        if len(centre) != 3:
            raise StationError(f"ball centre_m {data['centre_m']!r} needs three coordinates")
        return cls(centre_m=_triple(centre), radius_m=radius)


def _triple(values: np.ndarray | list[float]) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return x, y, z


def _pixel_ray(x_px: float, y_px: float, intrinsics: Intrinsics) -> np.ndarray:
    ray = np.array([(x_px - intrinsics.cx) / intrinsics.fx, -(y_px - intrinsics.cy) / intrinsics.fy, -1.0])
    return ray / np.linalg.norm(ray)


def reflect_view_rays(rays: np.ndarray, ball: BallGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Reflected world directions of unit view rays (…, 3) and the mask of rays that hit the ball.

    Rays that miss keep their own direction in the output (what the camera sees past the ball).
    """
    c = np.asarray(ball.centre_m, dtype=np.float64)
    b = rays @ c
    disc = b * b - (c @ c - ball.radius_m**2)
    hit = disc >= 0.0
    t = b - np.sqrt(np.where(hit, disc, 0.0))
    points = rays * t[..., None]
    normals = (points - c) / ball.radius_m
    cos_in = np.sum(rays * normals, axis=-1, keepdims=True)
    reflected = rays - 2.0 * cos_in * normals
    reflected /= np.linalg.norm(reflected, axis=-1, keepdims=True)
    return np.where(hit[..., None], reflected, rays), hit


def ball_points_for_directions(
    directions: np.ndarray, ball: BallGeometry, *, iterations: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """Points on the ball (…, 3) that reflect light from each unit world direction to the camera.

    The inverse of :func:`reflect_view_rays`. The reflection point lies in the plane of the
    camera, the ball centre and the direction; there the angle of the reflected ray grows
    monotonically with the angle of the surface normal away from the camera, from 0 at the
    ball's front to π − asin(R/d) at its rim, so bisection finds it to machine precision for
    any d/R (a fixed-point iteration stalls near the rim, where the mapping is stiff).
    Returns the points and a mask of directions outside the blind cone.
    """
    d = np.asarray(directions, dtype=np.float64)
    c = np.asarray(ball.centre_m, dtype=np.float64)
    e1 = -ball.axis
    cos_beta = np.clip(d @ e1, -1.0, 1.0)
    target = np.arccos(cos_beta)
    e2 = d - cos_beta[..., None] * e1
    e2_norm = np.linalg.norm(e2, axis=-1, keepdims=True)
    e2 = np.where(e2_norm > 1e-12, e2 / np.maximum(e2_norm, 1e-300), _any_perpendicular(e1))
    visible = target < np.pi - ball.blind_cone_half_angle_rad
    lo = np.zeros_like(target)
    hi = np.full_like(target, np.arccos(ball.radius_m / ball.distance_m))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        too_low = _reflected_angle(mid, ball.radius_m / ball.distance_m) < target
        lo = np.where(too_low, mid, lo)
        hi = np.where(too_low, hi, mid)
    alpha = 0.5 * (lo + hi)[..., None]
    normals = np.cos(alpha) * e1 + np.sin(alpha) * e2
    return c + ball.radius_m * normals, visible


def _reflected_angle(alpha: np.ndarray, r_over_d: float) -> np.ndarray:
    """Angle from the ball-to-camera axis of the ray reflected where the normal is at ``alpha``.

    Works in the plane's 2-D frame with the ball centre at the origin, the camera at
    (1, 0) and radius r/d; only ratios matter.
    """
    nx, ny = np.cos(alpha), np.sin(alpha)
    vx, vy = 1.0 - r_over_d * nx, -r_over_d * ny
    norm = np.hypot(vx, vy)
    vx, vy = vx / norm, vy / norm
    dot = nx * vx + ny * vy
    return np.arctan2(2.0 * dot * ny - vy, 2.0 * dot * nx - vx)


def _any_perpendicular(axis: np.ndarray) -> np.ndarray:
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    perp = np.cross(axis, helper)
    return perp / np.linalg.norm(perp)
