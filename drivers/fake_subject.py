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
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.drivers.camera import DepthSource

__all__ = ["BODY", "Ellipsoid", "FakeSubject", "SubjectTruth"]


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoid in body coordinates (metres; body origin at the torso centre)."""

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
        focal = focal_px if focal_px is not None else 1.6 * max(width, height)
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
        """Body and head rotations (3×3) at frame ``index``: a slow sway and nod."""
        t = index / self.fps if self.motion else 0.0
        yaw = np.radians(12.0) * np.sin(2 * np.pi * t / 6.0)
        nod = np.radians(8.0) * np.sin(2 * np.pi * t / 4.0)
        return _rotation_y(yaw), _rotation_y(yaw) @ _rotation_x(nod)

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
        shape = self._rays.shape[:2]
        best_t = np.full(shape, np.inf)
        normals = np.full((*shape, 3), np.nan, dtype=np.float32)
        part = np.full(shape, -1, dtype=np.int8)
        for k, piece in enumerate(BODY):
            rot = head_rot if piece.moves_with_head else body_rot
            pivot = HEAD_PIVOT if piece.moves_with_head else np.zeros(3)
            centre = self.centre_m + body_rot @ pivot + rot @ (np.asarray(piece.centre) - pivot)
            window = self._window(centre, max(piece.radii))
            rays = self._rays[window]
            radii = np.asarray(piece.radii)
            # Ray o = 0, direction r, in the ellipsoid's frame, scaled to a unit sphere.
            origin = (rot.T @ -centre) / radii
            direction = (rays @ rot) / radii
            a = np.sum(direction * direction, axis=-1)
            b = direction @ origin
            disc = b * b - a * (origin @ origin - 1.0)
            t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
            closer = (disc >= 0) & (t > 0) & (t < best_t[window])
            local = origin + t[closer][:, None] * direction[closer]
            n = (local / radii) @ rot.T
            best_t[window] = np.where(closer, t, best_t[window])
            normals[window][closer] = n / np.linalg.norm(n, axis=-1, keepdims=True)
            part[window][closer] = k
        depth = np.where(np.isfinite(best_t), -best_t * self._rays[..., 2], np.nan).astype(np.float32)
        return depth, normals, part

    def _window(self, centre: np.ndarray, radius: float) -> tuple[slice, slice]:
        """The pixel rectangle that a sphere of ``radius`` around ``centre`` can cover."""
        k = self.intrinsics
        u, v = k.project(centre)
        reach = k.fx * radius / max(-centre[2] - radius, 1e-6) + 2.0
        rows = slice(max(int(v - reach), 0), max(int(v + reach) + 1, 0))
        cols = slice(max(int(u - reach), 0), max(int(u + reach) + 1, 0))
        return rows, cols

    def texture(self, part: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Linear RGB albedo per pixel: the part's colour, with 4 cm horizontal stripes on the torso."""
        palette = np.array([piece.albedo_rgb for piece in BODY] + [(0.0, 0.0, 0.0)], dtype=np.float32)
        albedo = palette[part]  # part −1 (no subject) picks the final black entry
        torso = part == 0
        rows = np.nonzero(torso)[0]
        k = self.intrinsics
        height_m = -(rows - k.cy) / k.fy * depth[torso].astype(np.float64)
        stripes = np.floor(height_m / 0.04) % 2 == 0
        albedo[torso] *= np.where(stripes, np.float32(1.8), np.float32(1.0))[:, None]
        return albedo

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
