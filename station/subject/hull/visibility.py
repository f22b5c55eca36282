"""Whether the visual hull hides a point from a view, for its texture
(:mod:`station.subject.hull.texture`; Matusik, Buehler, Raskar, Gortler & McMillan 2000,
"Image-Based Visual Hulls"). X is a hull point of the virtual view, and the question is whether
hull lies between X and camera k (:data:`VISIBILITY_METHODS`):

- ``segment``, the float64 reference: the segment from X towards camera k, from
  ``surface_offset_m`` off X to where it leaves the rig's volume (there is no hull outside it),
  is sampled every ``segment_step_m``; it is blocked when a sample lies inside every other
  view's cone (the depth stage's definition of inside). An occluder shorter than the step along
  the segment may fall between samples (1 cm by default, under a finger's width), and hull
  within the offset of X does not count. The offset is 3 cm since a point of the true surface
  lies inside the hull by up to r (1 / cos(π / N) − 1) between the views (2.5 cm for a 30 cm
  sphere and 8 views), and the texture may be given the true depth; the depth stage's points
  lie on the hull itself. Its cost grows with N² and the volume's size: seconds at 512².
- ``zbuffer``, the stage's default, after Matusik et al. 2000, who judge visibility with the
  desired view's own hull samples: the virtual view's points are splatted into a z-buffer of
  each camera, ``zbuffer_cell_px`` pixels to a cell, and its 3 × 3 minimum taken so that no cell
  is left empty between splats. X is blocked when it lies behind the buffer at its cell by more
  than ``surface_offset_m`` plus the depth its own surface spans over that reach (the cells ×
  its slope to the camera, from the normal: shadow mapping's slope-scaled bias). Only the hull
  that the virtual camera sees is in the buffer, so X is also blocked when its surface faces
  away from camera k (its normal from the depth map's 4-neighbour stencil): that is the hull
  camera k sees and the virtual camera does not. It misses an occluder that neither the
  virtual camera nor the back-face test finds. Against ``segment``, the pixels that differ by
  over 0.02: 1.9% of a sphere with a small one before it, 0.7% of the fake rig's body at its
  true depth (``tests/subject/hull/test_texture.py``), 0.35% of it at its hull depth (256²).
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from station.core.registry import Method, Registry
from station.subject.hull.cones import box_interval, in_cone
from station.subject.hull.projection import Geometry
from station.subject.hull.silhouettes import Views

__all__ = ["MAX_SLOPE", "NORMAL_EDGE", "SLOPE_REACH_CELLS", "VISIBILITY_METHODS"]

NORMAL_EDGE = 0.05
"""A neighbour whose depth differs by more than this fraction is not used for the back-face
normal (the normals stage's default edge threshold)."""
SLOPE_REACH_CELLS = 2 * np.sqrt(2)
"""How far from X, in z-buffer cells, the nearest splat behind the 3 × 3 minimum may lie."""
MAX_SLOPE = 4.0
"""The slope (tan of the angle between the normal and the ray to the camera) at which the
z-buffer's allowance stops growing, 76°; a point with no normal gets this much too."""
SEGMENT_BLOCK = 32
"""Samples per segment that ``segment`` tests at once."""


def _segment_visibility(
    views: Views,
    geometry: Geometry,
    candidates: np.ndarray,
    *,
    surface_offset_m: float,
    segment_step_m: float,
) -> np.ndarray:
    """Whether the hull leaves each candidate (N, n) point clear to each view, sampling the
    segment towards the camera (the module docstring); False where not a candidate."""
    rig = geometry.optics.rig
    clear = np.zeros_like(candidates)
    for k in range(len(rig.cameras)):
        rows = np.flatnonzero(candidates[k])
        if not rows.size:
            continue
        centre = geometry.optics.centres[k]
        points = geometry.points_m[:, rows]
        # The segment lies on the line C_k + u (X − C_k), u = 1 at X; in view j its image is
        # e + u (h_j(X) − e), e being C_k's homogeneous image there.
        epipoles = geometry.optics.project(centre)[..., 0]
        others = [j for j in range(len(rig.cameras)) if j != k]
        lines = [(epipoles[j], geometry.homogeneous[j][:, rows] - epipoles[j][:, None]) for j in others]
        masks = [views.silhouettes[j] for j in others]
        length = np.linalg.norm(points - centre, axis=0)
        # The entry in float64, as the box's corners are, whatever the optics' type.
        directions = (points - centre).T.astype(np.float64)
        entry, _ = box_interval(centre[:, 0], directions, rig.volume_min_m, rig.volume_max_m)
        start = 1.0 - surface_offset_m / length
        step = segment_step_m / length
        blocked = np.zeros(rows.size, bool)
        looking = np.flatnonzero(start > entry)
        first = 0
        while looking.size:
            u = start[looking, None] - (first + np.arange(SEGMENT_BLOCK)) * step[looking, None]
            u = np.maximum(u, entry[looking, None])
            inside = _inside_cones([(e, b[:, looking]) for e, b in lines], masks, u)
            blocked[looking] = inside.any(axis=1)
            done = blocked[looking] | (u[:, -1] <= entry[looking])
            looking = looking[~done]
            first += SEGMENT_BLOCK
        clear[k, rows] = ~blocked
    return clear


def _inside_cones(
    lines: list[tuple[np.ndarray, np.ndarray]], masks: list[np.ndarray], u: np.ndarray
) -> np.ndarray:
    """Whether the points u (R, S) of R lines lie inside every view's cone, bool (R, S). A line's
    image in a view is a + u · b (a (3,), b (3, R), homogeneous); inside is :func:`in_cone`'s,
    as the depth stage defines the hull."""
    inside = np.ones(u.shape, bool)
    for (a, b), mask in zip(lines, masks, strict=True):
        homogeneous = (a[0] + u * b[0][:, None], a[1] + u * b[1][:, None], a[2] + u * b[2][:, None])
        inside &= in_cone(homogeneous, mask)[0]
    return inside


def _zbuffer_visibility(
    views: Views,
    geometry: Geometry,
    candidates: np.ndarray,
    *,
    surface_offset_m: float,
    zbuffer_cell_px: int,
) -> np.ndarray:
    """Whether each candidate (N, n) point faces each view and lies within ``surface_offset_m``
    of the front of the virtual view's hull points in that view's z-buffer; False elsewhere."""
    optics, points = geometry.optics, geometry.points_m
    normals = _normals(geometry)
    centres = optics.centres[..., 0]
    towards = centres @ normals - np.einsum("in,in->n", normals, points)  # n · (C_k − X), (N, n)
    distance_sq = np.sum(centres**2, axis=1)[:, None] - 2 * centres @ points + np.sum(points**2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cosine = towards / (np.linalg.norm(normals, axis=0) * np.sqrt(distance_sq))
        slope = np.sqrt(np.maximum(1 - cosine**2, 0)) / cosine
    slope = np.where(cosine > 0, np.minimum(slope, MAX_SLOPE), MAX_SLOPE)  # NaN: no normal
    cell = zbuffer_cell_px
    z = geometry.homogeneous[:, 2]
    tolerance = surface_offset_m + SLOPE_REACH_CELLS * cell * z / optics.focals * slope
    cell_columns, cell_rows = -(-geometry.optics.sizes.astype(np.intp) // cell)  # (N, 1) each
    across, down = np.floor((geometry.xy_px.transpose(1, 0, 2) + 0.5) / cell)  # (N, n) each
    in_image = geometry.pixel >= 0
    cells = np.where(in_image, down * cell_columns + across, 0).astype(np.intp)
    grow = np.ones((3, 3), np.uint8)
    clear = np.zeros_like(candidates)
    for k, (columns, rows) in enumerate(zip(cell_columns[:, 0], cell_rows[:, 0], strict=True)):
        nearest = np.full(columns * rows, np.inf, np.float32)
        np.minimum.at(nearest, cells[k, in_image[k]], z[k, in_image[k]].astype(np.float32))
        front = cv2.erode(nearest.reshape(rows, columns), grow, borderValue=np.inf).ravel()
        clear[k] = candidates[k] & ~(towards[k] < 0) & (z[k] <= front[cells[k]] + tolerance[k])
    return clear


def _normals(geometry: Geometry) -> np.ndarray:
    """The hull's normals (3, n) at the points, world, not normalised, from the depth map's
    4-neighbour stencil (the ``four`` method of :mod:`station.subject.normals`, which takes
    whole images; this takes only the points); 0 where a direction has no neighbour on the same
    surface, and such a point passes the back-face test."""
    virtual = geometry.optics.rig.virtual
    lens = virtual.intrinsics
    depth, rows, cols = geometry.depth_m, geometry.rows, geometry.cols
    z = depth[rows, cols]
    dtype = z.dtype

    def local(r: np.ndarray, c: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Points (3, n) in the virtual camera's frame."""
        x, y = (
            (c.astype(dtype) - dtype.type(lens.cx)) / dtype.type(lens.fx),
            (r.astype(dtype) - dtype.type(lens.cy)) / dtype.type(lens.fy),
        )
        return np.stack([x * depth_m, y * depth_m, depth_m])

    centre = local(rows, cols, z)
    tangents = []
    for step_r, step_c in ((0, 1), (1, 0)):
        ends = []
        for sign in (1, -1):
            r, c = rows + sign * step_r, cols + sign * step_c
            within = (r >= 0) & (r < lens.height) & (c >= 0) & (c < lens.width)
            r, c = np.where(within, r, rows), np.where(within, c, cols)
            near_z = depth[r, c]
            same = within & (np.abs(near_z - z) <= NORMAL_EDGE * z)  # NaN (no depth) is False
            ends.append(np.where(same, local(r, c, near_z), centre))
        tangents.append(ends[0] - ends[1])
    normal = np.cross(tangents[1], tangents[0], axis=0)
    normal = np.where(np.sum(normal * centre, axis=0) > 0, -normal, normal)  # towards the camera
    return virtual.pose.rotation.T.astype(normal.dtype) @ normal


VISIBILITY_METHODS: Registry[Callable[..., np.ndarray]] = Registry(
    "texture visibility",
    Method("segment", _segment_visibility, "samples of the segment to the camera, inside every cone"),
    Method(
        "zbuffer",
        _zbuffer_visibility,
        "Matusik et al. 2000: a z-buffer of the virtual view's hull points, and a back-face test",
    ),
)
"""How the texture decides that the hull hides a point from a view; each takes the views, the
frame's :class:`~station.subject.hull.projection.Geometry`, the candidates (N, n) and the
settings' knobs it names, and gives where each candidate is clear to each view."""
