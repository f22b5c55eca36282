"""A simulated Site B user: a head-and-shoulders of ellipsoids, with analytic normals.

Each frame ray-casts a 512×512 pinhole camera (looking down −Z) into a body made of
ellipsoids (torso, neck, head, nose), so depth, normals and the mask are exact. The
body sways slowly (yaw about the torso's vertical axis, and a head nod) so frames
change over time. Optional sensor-like noise follows a Kinect (v1, structured light), held to
the real frames of ``../shared/data/person`` by ``tests/drivers/test_fake_subject.py``:
Gaussian depth noise σ = ``noise_scale`` · z², then the sensor's disparity steps (1/z rounded
to multiples of ``DISPARITY_STEP``: 2 mm steps at 0.85 m, as the real frames have), and no
reading wherever the surface grazes the view (|n·v| < ``GRAZING_COSINE``), so the outline is
ringed by holes as a real Kinect's is. Measured with 7×7 plane fits, σ/z² is 1.29e-3 /m here
against 1.24e-3 /m on the real frames, and seen as they were (640×480, a 525 px lens,
``distance_m=0.9``) σ is 0.80, 0.86, 1.00 mm at 0.75–0.9 m against their 0.74, 0.87, 0.92 mm.
The texture is linear RGB: skin on the head, a striped shirt on the torso.

The body is cast by one function for every fake that films it, :func:`cast_body`: any world
rays (this camera's, or :mod:`~station.drivers.fake_rig`'s ring of cameras) against the body
posed by a :class:`BodyPose`, returning the exact hit distance, normal, part and point.
:func:`sway` is its motion and :func:`body_albedo` its texture, shared the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.drivers.camera import DepthSource

__all__ = [
    "BODY",
    "BodyHits",
    "BodyPose",
    "Ellipsoid",
    "FakeSubject",
    "SubjectTruth",
    "body_albedo",
    "cast_body",
    "sway",
]


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoid in body coordinates (metres; +Y up, the face towards +Z; the origin on the torso's
    axis at its top, the shoulders' height)."""

    name: str
    centre: tuple[float, float, float]
    radii: tuple[float, float, float]
    albedo_rgb: tuple[float, float, float]
    moves_with_head: bool = False


BODY = (
    Ellipsoid("torso", (0.0, -0.2, 0.0), (0.25, 0.2, 0.12), (0.12, 0.22, 0.45)),
    Ellipsoid("neck", (0.0, 0.05, 0.0), (0.055, 0.08, 0.055), (0.62, 0.42, 0.32), True),
    Ellipsoid("head", (0.0, 0.2, 0.01), (0.085, 0.115, 0.095), (0.66, 0.45, 0.35), True),
    Ellipsoid("nose", (0.0, 0.19, 0.1), (0.015, 0.03, 0.022), (0.70, 0.45, 0.36), True),
)
BODY_CENTRE_M = np.array([0.0, 0.0, -1.3])
"""Where the body origin sits in the camera frame by default (``distance_m`` moves it along −Z)."""
HEAD_PIVOT = np.array([0.0, 0.05, 0.0])
DISPARITY_STEP = 2.8e-3
"""The sensor's depth step as 1/z (per metre): a step of 2.8e-3 · z² metres, 2 mm at 0.85 m."""
GRAZING_COSINE = 0.3
"""|n·v| under which the sensor gets no reading (beyond about 73° from the view)."""
FOCAL_PER_PIXEL = 1.6
"""The default focal length in pixels per pixel of the image's longer side."""
STRIPE_M = 0.04
"""The height of each of the shirt's horizontal stripes; every other one is STRIPE_GAIN brighter."""
STRIPE_GAIN = 1.8


@dataclass(frozen=True)
class BodyPose:
    """Where the body stands and how it is turned, in some world frame (metres).

    A body point p (body coordinates: +Y up, the face towards +Z) is at
    ``position_m + body_rotation · p`` in the world; the head's pieces turn by ``head_rotation``
    about :data:`HEAD_PIVOT` instead: ``position_m + body_rotation · HEAD_PIVOT +
    head_rotation · (p − HEAD_PIVOT)``.
    """

    position_m: np.ndarray
    body_rotation: np.ndarray
    head_rotation: np.ndarray


@dataclass(frozen=True)
class BodyHits:
    """Where rays (…) first meet the body: ``distance_m`` along each unit ray (NaN: a miss),
    the world unit ``normals`` (…, 3) and ``points_m`` (…, 3) (NaN on a miss), and ``part``,
    the index into :data:`BODY` (−1 on a miss)."""

    distance_m: np.ndarray
    normals: np.ndarray
    points_m: np.ndarray
    part: np.ndarray


def sway(t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Body and head rotations (3×3) at time ``t_s``: a 12° yaw every 6 s, an 8° nod every 4 s."""
    yaw = np.radians(12.0) * np.sin(2 * np.pi * t_s / 6.0)
    nod = np.radians(8.0) * np.sin(2 * np.pi * t_s / 4.0)
    return _rotation_y(yaw), _rotation_y(yaw) @ _rotation_x(nod)


def cast_body(origins_m: np.ndarray, directions: np.ndarray, pose: BodyPose) -> BodyHits:
    """The first hit of each ray (``origins_m`` (…, 3) or one (3,) for all, unit ``directions``
    (…, 3), world frame) with the body in ``pose``: exact ray–ellipsoid intersections.

    Each ellipsoid is tried only on the rays that pass within its bounding sphere, so a piece
    costs in proportion to the pixels it may cover.
    """
    shape = directions.shape[:-1]
    rays = directions.reshape(-1, 3)
    origins = np.broadcast_to(origins_m, directions.shape).reshape(-1, 3)
    best_t = np.full(rays.shape[0], np.inf)
    normals = np.full(rays.shape, np.nan)
    part = np.full(rays.shape[0], -1, dtype=np.int8)
    for k, piece in enumerate(BODY):
        rot = pose.head_rotation if piece.moves_with_head else pose.body_rotation
        pivot = HEAD_PIVOT if piece.moves_with_head else np.zeros(3)
        centre = pose.position_m + pose.body_rotation @ pivot + rot @ (np.asarray(piece.centre) - pivot)
        near = np.flatnonzero(_near_sphere(origins_m, directions, centre, max(piece.radii)))
        radii = np.asarray(piece.radii)
        # Each ray in the ellipsoid's frame, scaled to a unit sphere.
        origin = ((origins[near] - centre) @ rot) / radii
        direction = (rays[near] @ rot) / radii
        a = np.sum(direction * direction, axis=-1)
        b = np.sum(direction * origin, axis=-1)
        disc = b * b - a * (np.sum(origin * origin, axis=-1) - 1.0)
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        closer = (disc >= 0) & (t > 0) & (t < best_t[near])
        local = origin[closer] + t[closer][:, None] * direction[closer]
        n = (local / radii) @ rot.T
        hit = near[closer]
        best_t[hit] = t[closer]
        normals[hit] = n / np.linalg.norm(n, axis=-1, keepdims=True)
        part[hit] = k
    distance = np.where(np.isfinite(best_t), best_t, np.nan)
    points = origins + distance[:, None] * rays
    return BodyHits(
        distance_m=distance.reshape(shape),
        normals=normals.reshape(*shape, 3),
        points_m=points.reshape(*shape, 3),
        part=part.reshape(shape),
    )


def body_albedo(part: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Linear RGB albedo (…, 3) float32 of each pixel's ``part`` (−1: none, black): the part's
    colour, the torso's in :data:`STRIPE_M` horizontal stripes by ``height_m``, the height above
    the body origin."""
    palette = np.array([piece.albedo_rgb for piece in BODY] + [(0.0, 0.0, 0.0)], dtype=np.float32)
    albedo = palette[part]  # part −1 (no subject) picks the final black entry
    torso = part == 0  # BODY[0]
    stripes = np.floor(height_m[torso] / STRIPE_M) % 2 == 0
    albedo[torso] *= np.where(stripes, np.float32(STRIPE_GAIN), np.float32(1.0))[:, None]
    return albedo


def _near_sphere(
    origins_m: np.ndarray, directions: np.ndarray, centre: np.ndarray, radius: float
) -> np.ndarray:
    """Which rays pass within ``radius`` (with a hair of slack) of ``centre``, ahead of their origin."""
    offset = centre - origins_m
    along = np.einsum("...i,...i->...", directions, offset)
    reach = radius * (1.0 + 1e-9) + 1e-9
    apart = np.einsum("...i,...i->...", offset, offset)
    # The squared distance from the centre to the ray's closest point (its origin when behind it).
    return apart - along * np.maximum(along, 0.0) <= reach * reach


@dataclass(frozen=True)
class SubjectTruth:
    """The exact normals (camera frame, unit, NaN off the subject) and which part each pixel shows."""

    normals: np.ndarray
    part: np.ndarray


class FakeSubject(DepthSource):
    """The simulated depth-plus-texture source; ``read()`` never ends."""

    def __init__(
        self,
        *,
        width: int = 512,
        height: int = 512,
        focal_px: float | None = None,
        distance_m: float = float(-BODY_CENTRE_M[2]),
        noise: bool = False,
        noise_scale: float = 1.0e-3,
        motion: bool = True,
        fps: float = 30.0,
        seed: int = 0,
        source_id: str = "fake-subject",
    ) -> None:
        if width < 8 or height < 8:
            raise StationError(f"a subject image of {width}×{height} is too small; use at least 8×8")
        if not distance_m > 0.5:
            raise StationError(f"a subject {distance_m} m away would reach the camera; use over 0.5 m")
        if not fps > 0:
            raise StationError(f"fps={fps} must be positive")
        focal = focal_px if focal_px is not None else FOCAL_PER_PIXEL * max(width, height)
        self.intrinsics = Intrinsics(focal, focal, (width - 1) / 2, (height - 1) / 2, width, height)
        self.centre_m = np.array([0.0, 0.0, -distance_m])
        self.noise = noise
        self.noise_scale = noise_scale
        self.motion = motion
        self.fps = fps
        self.source_id = source_id
        self._rng = np.random.default_rng(seed)
        self._rays = self.intrinsics.view_rays()
        self._index = 0
        self._truth: SubjectTruth | None = None

    @property
    def truth(self) -> SubjectTruth:
        """The analytic normals and body parts of the frame read last."""
        if self._truth is None:
            raise StationError("the fake subject knows the truth of a frame only once it is read")
        return self._truth

    def pose(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Body and head rotations (3×3) at frame ``index``: the :func:`sway`, or none without motion."""
        return sway(index / self.fps if self.motion else 0.0)

    def read(self) -> SubjectFrame:
        depth, normals, part = self.render(self._index)
        texture = self.texture(part, depth)
        if self.noise:
            depth = self._add_sensor_noise(depth, normals)
        self._truth = SubjectTruth(normals=normals, part=part)
        frame = SubjectFrame(
            depth_m=depth,
            texture_rgb=texture,
            intrinsics=self.intrinsics,
            timestamp_s=time.monotonic(),
            sequence=self._index,
            source_id=self.source_id,
        )
        self._index += 1
        return frame

    def render(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact z-depth (float32, NaN off the body), unit normals and part index (−1 = none)."""
        body_rot, head_rot = self.pose(index)
        hits = cast_body(np.zeros(3), self._rays, BodyPose(self.centre_m, body_rot, head_rot))
        depth = (-hits.distance_m * self._rays[..., 2]).astype(np.float32)
        return depth, hits.normals.astype(np.float32), hits.part

    def texture(self, part: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Linear RGB albedo per pixel (:func:`body_albedo`), the stripes by each pixel's height."""
        k = self.intrinsics
        _, rows = k.pixel_centres()
        return body_albedo(part, -(rows - k.cy) / k.fy * depth.astype(np.float64))

    def _add_sensor_noise(self, depth: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Gaussian noise σ = ``noise_scale`` · z², the disparity steps, and holes at grazing angles."""
        noisy = depth.copy()
        present = np.isfinite(depth)
        z = depth[present].astype(np.float64)
        z = z + self.noise_scale * z * z * self._rng.standard_normal(z.size)
        noisy[present] = 1.0 / (np.round(1.0 / (z * DISPARITY_STEP)) * DISPARITY_STEP)
        noisy[present & (np.abs(np.sum(normals * self._rays, axis=-1)) < GRAZING_COSINE)] = np.nan
        return noisy


def _rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rotation_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
