"""The hull's points of one frame and their images in the rig's views, as the visual hull's
texture (:mod:`station.subject.hull.texture`) takes them: each virtual pixel with depth gives the
point X at that z-depth on its ray, projected into every view with the pinhole model of the
view's K (Matusik, Buehler, Raskar, Gortler & McMillan 2000, "Image-Based Visual Hulls").

:class:`Optics` is what of the rig this needs, computed once per rig in one float type (float64
for the reference, float32 for the numpy stage); :func:`hull_points` gives a frame's
:class:`Geometry`, which the visibility tests and the blend read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.rig import Rig
from station.subject.hull.cones import NEAR_M

__all__ = ["Geometry", "Optics", "hull_points"]


@dataclass(frozen=True)
class Optics:
    """What the texture needs of a rig, computed once, in one float type (float64 for the
    reference, float32 for the stage)."""

    rig: Rig
    directions: np.ndarray
    """(H, W, 3): the world step along each virtual pixel's ray per metre of z-depth."""
    matrices: np.ndarray
    """(3N, 3): K_k R_k of every view, stacked, so that K_k (R_k X + t_k) = matrices X + offsets."""
    offsets: np.ndarray
    """(3N, 1): K_k t_k of every view, stacked."""
    centres: np.ndarray
    """(N, 3, 1): the views' centres."""
    sizes: np.ndarray
    """(2, N, 1): the views' widths and heights in pixels."""
    focals: np.ndarray
    """(N, 1): the views' shorter focal lengths in pixels."""

    @classmethod
    def of(cls, rig: Rig, dtype: type) -> Optics:
        _, rays = rig.virtual.rays_world()
        directions = rays / (rays @ rig.virtual.pose.rotation[2])[..., None]
        matrices = np.concatenate([c.matrix @ c.pose.rotation for c in rig.cameras])
        offsets = np.concatenate([c.matrix @ c.pose.translation for c in rig.cameras])[:, None]
        centres = np.stack([c.pose.centre_m for c in rig.cameras])[..., None]
        sizes = np.array([[[c.intrinsics.width], [c.intrinsics.height]] for c in rig.cameras]).transpose(
            1, 0, 2
        )
        focals = np.array([[min(c.intrinsics.fx, c.intrinsics.fy)] for c in rig.cameras])
        arrays = (directions, matrices, offsets, centres, sizes, focals)
        return cls(rig, *(a.astype(dtype) for a in arrays))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Homogeneous pixels (N, 3, n) of world points (3, n) in every view; the third is z."""
        return (self.matrices @ points_m + self.offsets).reshape(len(self.rig.cameras), 3, -1)


@dataclass(frozen=True)
class Geometry:
    """The hull points of one frame and their images in the views."""

    optics: Optics
    depth_m: np.ndarray
    """The virtual z-depth (H, W), NaN where none."""
    rows: np.ndarray
    cols: np.ndarray
    """The virtual pixels with depth (n,), row-major."""
    points_m: np.ndarray
    """X (3, n), world."""
    homogeneous: np.ndarray
    """(N, 3, n): K_k (R_k X + t_k) in each view k; the third is X's z there."""
    xy_px: np.ndarray
    """(N, 2, n): X's pinhole pixel in each view."""
    pixel: np.ndarray
    """(N, n): the flat index of X's nearest pixel in each view's image, −1 where X is outside
    it or less than ``NEAR_M`` in front of the camera."""


def hull_points(optics: Optics, depth: np.ndarray, pixels: np.ndarray) -> Geometry:
    """The hull points of (checked) ``depth`` at its flat ``pixels`` and their images in every view."""
    rig = optics.rig
    dtype = optics.directions.dtype
    rows, cols = np.divmod(pixels, rig.virtual.intrinsics.width)
    z = depth[rows, cols]
    points = rig.virtual.pose.centre_m[:, None].astype(dtype) + optics.directions[rows, cols].T * z
    homogeneous = optics.project(points)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = homogeneous[:, :2] / homogeneous[:, 2:]
        column, row = np.floor(xy + 0.5).transpose(1, 0, 2)
    width, height = optics.sizes
    inside = (homogeneous[:, 2] >= NEAR_M) & (column >= 0) & (column < width) & (row >= 0) & (row < height)
    pixel = np.where(inside, row * width + column, -1).astype(np.intp)
    return Geometry(optics, depth, rows, cols, points, homogeneous, xy, pixel)
