"""Normals from a depth map, only where depth exists (the paper's §4).

Depth is back-projected to camera-space points; the normal is the cross product of
the horizontal and vertical tangents, oriented towards the camera. A neighbour across
a depth jump (|Δz| > ``edge_threshold`` · z) is not used; where one side of a pixel is
missing the tangent is taken one-sided from the side that remains, so silhouette
pixels still get a normal. A pixel with no usable neighbour on an axis is invalid.

Methods (``NORMAL_METHODS``):

- ``central4``: the 4-neighbour central difference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from station.errors import StationError
from station.frames import SubjectFrame

__all__ = ["NORMAL_METHODS", "NormalMap", "NormalsStage", "central4_normals"]

DEFAULT_EDGE_THRESHOLD = 0.05


@dataclass(frozen=True)
class NormalMap:
    """Unit normals (H, W, 3) float32 in the subject camera's frame (NaN where invalid), and the mask."""

    normals: np.ndarray
    valid: np.ndarray
    points_m: np.ndarray
    sequence: int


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


def central4_normals(points: np.ndarray, z: np.ndarray, edge_threshold: float) -> np.ndarray:
    """Normals (H, W, 3) float64 from the 4-neighbour stencil; NaN where there is none.

    ``points`` are camera-space points (H, W, 3) and ``z`` their depth (NaN = none), float64.
    """
    du, along_u = _tangent(points, z, 1, edge_threshold)
    dv, along_v = _tangent(points, z, 0, edge_threshold)
    normals = np.cross(dv, du)
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    good = along_u & along_v & (length[..., 0] > 0)
    normals = normals / np.where(length > 0, length, 1.0)
    normals = np.where((np.sum(normals * points, axis=-1) < 0)[..., None], normals, -normals)
    return np.where(good[..., None], normals, np.nan)


NORMAL_METHODS: dict[str, Callable[[np.ndarray, np.ndarray, float], np.ndarray]] = {
    "central4": central4_normals,
}


class NormalsStage:
    """SubjectFrame → :class:`NormalMap` with one of :data:`NORMAL_METHODS`."""

    name = "normals"

    def __init__(self, method: str = "central4", edge_threshold: float = DEFAULT_EDGE_THRESHOLD) -> None:
        if method not in NORMAL_METHODS:
            raise StationError(f"unknown normal method {method!r}; choose one of {', '.join(NORMAL_METHODS)}")
        if not 0 < edge_threshold < 1:
            raise StationError(f"edge threshold {edge_threshold} must lie between 0 and 1")
        self.method = NORMAL_METHODS[method]
        self.edge_threshold = edge_threshold

    def __call__(self, frame: SubjectFrame) -> NormalMap:
        present = frame.mask & np.isfinite(frame.depth_m) & (frame.depth_m > 0)
        z = np.where(present, frame.depth_m, np.nan).astype(np.float64)
        points = frame.intrinsics.back_project(z)
        normals = self.method(points, z, self.edge_threshold)
        valid = np.all(np.isfinite(normals), axis=-1)
        return NormalMap(
            normals=normals.astype(np.float32),
            valid=valid,
            points_m=points.astype(np.float32),
            sequence=frame.sequence,
        )
