"""Normals from a depth map, only where depth exists (the paper's §4).

Depth is back-projected to camera-space points (the subject camera looks down −Z; normals
are unit vectors in that frame, turned towards the camera). A neighbour across a depth
jump (|Δz| > ``edge_threshold`` · z) is not used, so silhouette pixels still get a normal
from the side that remains; a pixel with nothing usable is invalid.

Methods (``NORMAL_METHODS``), each with its float64 numpy reference here:

- ``four``: the 4-neighbour form, the cross product of the central differences (the sum
  of the four triangles' normals), one-sided where a neighbour is missing;
- ``eight``: the paper's average over the 8 triangles between the pixel and consecutive
  pairs of its 8 neighbours (area-weighted), over the triangles whose corners remain;
- ``adaptive``: the paper's choice by local complexity: ``four`` where the surface is
  smooth (second differences of depth along both axes under ``ADAPTIVE_CURVATURE`` · z),
  ``eight`` elsewhere and wherever a neighbour is missing;
- ``smoothed``: a bilateral filter on depth (edge-aware: its range σ is a fraction of
  the depth, so it does not blur across a silhouette) before ``eight``, for sensor noise.
  It is the default: real depth is noisy, and on real Kinect frames the 3×3 stencils are
  18–22° off (``tests/subject/test_depth_noise.py``).

Pixel coordinates follow OpenCV: pixel (column i, row j) back-projects through (i, j).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.core.products import NormalMap
from station.core.registry import BACKENDS, Method, Registry, check_choice
from station.kernels.normals import NormalsKernel
from station.kernels.runtime import runtime

__all__ = [
    "NORMAL_METHODS",
    "NormalsSettings",
    "NormalsStage",
    "adaptive_normals",
    "bilateral_depth",
    "bilateral_depth_reference",
    "eight_normals",
    "four_normals",
    "points32",
]

ADAPTIVE_CURVATURE = 0.002
"""Second difference of depth, as a fraction of depth, under which ``adaptive`` takes four neighbours."""
SMOOTHING_RADIUS_PX = 6
SMOOTHING_SPACE_PX = 4.0
SMOOTHING_RANGE = 0.02
"""The bilateral filter's range σ in log depth: 2% of the depth, 2.6 cm at 1.3 m, ten times the
fake Kinect's noise there, and far under a silhouette's jump."""
MISSING_LOG_DEPTH = -30.0

# The 8 neighbours in turn around the pixel: (row step, column step), E, NE, N, NW, W, SW, S, SE.
RING = ((0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1))


def _neighbour(a: np.ndarray, step: int, axis: int) -> np.ndarray:
    """``a`` moved so each pixel sees its neighbour ``step`` away along ``axis``; NaN past the edge."""
    out = np.full_like(a, np.nan)
    src = [slice(None)] * a.ndim
    dst = [slice(None)] * a.ndim
    src[axis], dst[axis] = (
        (slice(step, None), slice(None, -step)) if step > 0 else (slice(None, step), slice(-step, None))
    )
    out[tuple(dst)] = a[tuple(src)]
    return out


def _shifted(a: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Each pixel's neighbour ``rows`` down and ``cols`` right; NaN past the edge."""
    out = a
    if rows:
        out = _neighbour(out, rows, 0)
    if cols:
        out = _neighbour(out, cols, 1)
    return out


def _oriented(normals: np.ndarray, points: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Unit normals turned towards the camera (at the origin); NaN where not ``good``."""
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    good = good & (length[..., 0] > 0)
    normals = normals / np.where(length > 0, length, 1.0)
    normals = np.where((np.sum(normals * points, axis=-1) < 0)[..., None], normals, -normals)
    return np.where(good[..., None], normals, np.nan)


def _tangent(
    points: np.ndarray, z: np.ndarray, axis: int, edge_threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tangent along ``axis`` from whichever neighbours lie on the same surface, and where one does."""
    ends = []
    found = np.zeros(z.shape, dtype=bool)
    for step in (1, -1):
        near_z = _neighbour(z, step, axis)
        same_surface = np.abs(near_z - z) <= edge_threshold * z
        ends.append(np.where(same_surface[..., None], _neighbour(points, step, axis), points))
        found |= same_surface
    return ends[0] - ends[1], found


def four_normals(points: np.ndarray, z: np.ndarray, edge_threshold: float) -> np.ndarray:
    """Normals (H, W, 3) float64 from the 4-neighbour stencil; NaN where there is none.

    ``points`` are camera-space points (H, W, 3) and ``z`` their depth (NaN = none), float64.
    """
    du, along_u = _tangent(points, z, 1, edge_threshold)
    dv, along_v = _tangent(points, z, 0, edge_threshold)
    return _oriented(np.cross(dv, du), points, along_u & along_v)


def eight_normals(points: np.ndarray, z: np.ndarray, edge_threshold: float) -> np.ndarray:
    """Normals (H, W, 3) float64 from the 8 triangles around each pixel; NaN where none remains."""
    offsets, usable = [], []
    for rows, cols in RING:
        near_z = _shifted(z, rows, cols)
        usable.append(np.abs(near_z - z) <= edge_threshold * z)
        offsets.append(_shifted(points, rows, cols) - points)
    total = np.zeros_like(points)
    any_triangle = np.zeros(z.shape, bool)
    for k in range(8):
        both = usable[k] & usable[(k + 1) % 8]
        total += np.where(both[..., None], np.cross(offsets[(k + 1) % 8], offsets[k]), 0.0)
        any_triangle |= both
    return _oriented(total, points, any_triangle)


def adaptive_normals(points: np.ndarray, z: np.ndarray, edge_threshold: float) -> np.ndarray:
    """``four`` where the depth is locally smooth and complete, ``eight`` elsewhere."""
    curvature = np.maximum(
        np.abs(_neighbour(z, 1, 1) + _neighbour(z, -1, 1) - 2 * z),
        np.abs(_neighbour(z, 1, 0) + _neighbour(z, -1, 0) - 2 * z),
    )
    smooth = curvature <= ADAPTIVE_CURVATURE * z  # NaN (a missing neighbour) compares False
    return np.where(
        smooth[..., None], four_normals(points, z, edge_threshold), eight_normals(points, z, edge_threshold)
    )


def bilateral_depth(z: np.ndarray) -> np.ndarray:
    """Depth (NaN = none) through OpenCV's bilateral filter on log depth, so its range σ
    (``SMOOTHING_RANGE``) is relative to depth; missing depth is a far value with no weight.

    Only the box around the pixels with depth (plus the filter's radius) is filtered: outside
    it there is nothing to smooth, and a subject fills well under half of a 512² frame.
    """
    present = np.isfinite(z)
    out = np.full(z.shape, np.nan)
    if not present.any():
        return out
    rows, cols = np.flatnonzero(present.any(axis=1)), np.flatnonzero(present.any(axis=0))
    r = SMOOTHING_RADIUS_PX
    box = (
        slice(max(rows[0] - r, 0), min(rows[-1] + r + 1, z.shape[0])),
        slice(max(cols[0] - r, 0), min(cols[-1] + r + 1, z.shape[1])),
    )
    log_z, offset = _log_depth(z[box])
    filtered = cv2.bilateralFilter(log_z.astype(np.float32), 2 * r + 1, SMOOTHING_RANGE, SMOOTHING_SPACE_PX)
    out[box] = np.where(present[box], np.exp(filtered.astype(np.float64) + offset), np.nan)
    return out


def _log_depth(z: np.ndarray) -> tuple[np.ndarray, float]:
    """log depth less its median (so float32 holds millimetres as well as metres), the median,
    and missing depth as a far value."""
    present = np.isfinite(z)
    log_z = np.log(np.where(present, z, 1.0))
    offset = float(np.median(log_z[present])) if present.any() else 0.0
    return np.where(present, log_z - offset, MISSING_LOG_DEPTH), offset


def bilateral_depth_reference(z: np.ndarray) -> np.ndarray:
    """The float64 twin of :func:`bilateral_depth`: the direct sum over the same round window."""
    log_z, offset = _log_depth(z)
    total = np.zeros_like(log_z)
    weight = np.zeros_like(log_z)
    r = SMOOTHING_RADIUS_PX
    height, width = log_z.shape
    padded = np.pad(log_z, r, mode="reflect")  # OpenCV's default border
    for rows in range(-r, r + 1):
        for cols in range(-r, r + 1):
            if rows * rows + cols * cols > r * r:
                continue
            near = padded[r + rows : r + rows + height, r + cols : r + cols + width]
            w = np.exp(
                -(rows * rows + cols * cols) / (2 * SMOOTHING_SPACE_PX**2)
                - (near - log_z) ** 2 / (2 * SMOOTHING_RANGE**2)
            )
            total += w * near
            weight += w
    return np.where(np.isfinite(z), np.exp(total / weight + offset), np.nan)


SMOOTHED = "smoothed"
"""The method that filters the depth before its stencil."""
NORMAL_METHODS: Registry[Callable[[np.ndarray, np.ndarray, float], np.ndarray]] = Registry(
    "normal method",
    Method("four", four_normals, "the 4-neighbour form: the cross product of central differences"),
    Method("eight", eight_normals, "the paper's average of the 8 triangles around the pixel"),
    Method("adaptive", adaptive_normals, "the paper's choice of 4 or 8 neighbours by local complexity"),
    Method(SMOOTHED, eight_normals, "a bilateral filter on log depth (OpenCV), then the 8 triangles"),
)
"""Stencils by name, each the float64 reference of its kernel; ``smoothed`` runs
:func:`bilateral_depth` on the depth first."""


@dataclass(frozen=True)
class NormalsSettings:
    """``[normals]``: the stencil, where a depth jump cuts it, and where it runs."""

    method: str = SMOOTHED
    """One of :data:`NORMAL_METHODS`, ``smoothed`` by default since real depth is noisy: on the
    Kinect frames of ``../shared/data/person`` it is 5.1° (median) from the reference normal map
    against 19–22° for the 3×3 stencils, and 0.03–0.3° from the truth on clean fake depth."""
    edge_threshold: float = 0.05
    """A neighbour whose depth differs by more than this fraction of the pixel's is not used."""
    backend: str = "opencl"
    """Where the normals run: one of :data:`~station.core.registry.BACKENDS` (numpy is the float64
    reference)."""

    def __post_init__(self) -> None:
        NORMAL_METHODS.check(self.method)
        if not 0 < self.edge_threshold < 1:
            raise StationError(f"edge threshold {self.edge_threshold} must lie between 0 and 1")
        check_choice("normals backend", self.backend, BACKENDS)


class NormalsStage:
    """SubjectFrame → :class:`NormalMap` by the settings' method, on OpenCL
    (``kernels/normals.cl``, float32) or in the float64 numpy reference."""

    name = "normals"

    def __init__(self, settings: NormalsSettings | None = None, *, device: str | None = None) -> None:
        self.settings = s = settings or NormalsSettings()
        self.stencil = "eight" if s.method == SMOOTHED else s.method
        self.smooth = s.method == SMOOTHED
        self.device = device
        self._kernel: NormalsKernel | None = None

    def __call__(self, frame: SubjectFrame) -> NormalMap:
        present = frame.mask & np.isfinite(frame.depth_m) & (frame.depth_m > 0)
        threshold = self.settings.edge_threshold
        if self.settings.backend == "opencl":
            z32 = np.where(present, frame.depth_m, np.float32(np.nan)).astype(np.float32)
            if self.smooth:
                z32 = bilateral_depth(z32).astype(np.float32)
            if self._kernel is None:
                self._kernel = NormalsKernel(
                    runtime(self.device), self.stencil, threshold, ADAPTIVE_CURVATURE
                )
            k = frame.intrinsics
            normals, valid = self._kernel(z32, (k.fx, k.fy, k.cx, k.cy))
            return NormalMap(normals, valid, points32(z32, frame.intrinsics), frame.sequence)
        z = np.where(present, frame.depth_m, np.nan).astype(np.float64)
        if self.smooth:
            z = bilateral_depth(z)
        points = frame.intrinsics.back_project(z)
        normals = NORMAL_METHODS.call(self.settings.method, points, z, threshold).astype(np.float32)
        valid = np.all(np.isfinite(normals), axis=-1)
        return NormalMap(normals, valid, points.astype(np.float32), frame.sequence)


def points32(z: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points (H, W, 3) float32 for float32 depth, as :meth:`Intrinsics.back_project`."""
    height, width = z.shape
    ax = ((np.arange(width) - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    ay = (-(np.arange(height) - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    return cv2.merge([z * ax[None, :], z * ay[:, None], -z])
