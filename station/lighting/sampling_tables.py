"""The summed-area tables of the cut samplers (:mod:`station.lighting.sampling`) and their cuts.

:class:`Tables` holds, in float64, the running sums of a lat-long map that median cut and
variance minimisation query (luminous power, RGB power, power times direction and, for variance
minimisation, the moments of luminous power); :class:`Workspace` keeps their buffers between
frames. :func:`median_split` and :func:`variance_split` (:func:`variance_split_box` for one box)
cut boxes (r0, r1, c0, c1) of the map in two by each sampler's rule, :func:`box_variance` is the
power-weighted angular variance they minimise, and :meth:`Tables.regions` turns boxes into
lights. They are apart from the samplers so that :mod:`station.lighting.coherent`, which mends a
partition from map to map, and the samplers share them, and each module stays small.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from station.core.colour import LUMINANCE32
from station.core.envmap import (
    box_centre_directions,
    latlong_directions,
    latlong_elevations,
    row_edge_elevations,
)

__all__ = [
    "Box",
    "Regions",
    "Tables",
    "Workspace",
    "box_variance",
    "median_split",
    "variance_split",
    "variance_split_box",
]

Regions = tuple[np.ndarray, np.ndarray, np.ndarray]
Box = tuple[int, int, int, int]


@functools.cache
def _directions32(width: int, height: int) -> np.ndarray:
    dirs = latlong_directions(width, height).astype(np.float32)
    dirs.flags.writeable = False
    return dirs


class Workspace:
    """Buffers for the cut samplers at one map size, kept between calls by whoever calls
    them every frame (the lights stage). Fresh buffers cost more than the arithmetic: the
    tables for 360×180 took 2.1 ms allocated anew and 0.5 ms in kept buffers here.
    Not for two threads at once."""

    def __init__(self, width: int, height: int) -> None:
        self.shape = (height, width)
        self.solid3 = np.empty((height, width, 3), np.float32)
        self.power = np.empty((height, width, 3), np.float32)
        self.lum = np.empty((height, width), np.float32)
        self.lum3 = np.empty((height, width, 3), np.float32)
        self.weighted = np.empty((height, width, 3), np.float32)
        self.lum_sat = np.empty((height + 1, width + 1), np.float64)
        self.power_sat = np.empty((height + 1, width + 1, 3), np.float64)
        self.weighted_sat = np.empty((height + 1, width + 1, 3), np.float64)
        self.moments: np.ndarray | None = None  # variance minimisation's, made when first asked for
        self.moments_sat: np.ndarray | None = None

    def moment_buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """The six moments per texel (H, W, 6) and their table (H + 1, W + 1, 6), float64."""
        if self.moments is None or self.moments_sat is None:
            height, width = self.shape
            self.moments = np.empty((height, width, 6), np.float64)
            self.moments_sat = np.empty((height + 1, width + 1, 6), np.float64)
        return self.moments, self.moments_sat


class Tables:
    """Summed-area tables (float64, OpenCV's integral) of what the cut samplers query:
    luminous power, RGB power and luminous power times direction; for variance
    minimisation also the first and second moments of luminous power in latitude v and in
    longitude u (those weighted by cos² latitude, so u distances are true angles)."""

    def __init__(
        self, radiance: np.ndarray, solid: np.ndarray, moments: bool, workspace: Workspace | None = None
    ) -> None:
        height, width = solid.shape
        w = (
            workspace
            if workspace is not None and workspace.shape == (height, width)
            else Workspace(width, height)
        )
        # Each texel's value is float32 (as the radiance is, to 1e-7); the tables add them up
        # in float64, so a sun 1e5× the sky keeps its energy.
        s32 = solid.astype(np.float32)
        cv2.merge([s32, s32, s32], dst=w.solid3)
        cv2.multiply(np.asarray(radiance, np.float32), w.solid3, dst=w.power)
        cv2.transform(w.power, LUMINANCE32[None], dst=w.lum)
        cv2.merge([w.lum, w.lum, w.lum], dst=w.lum3)
        cv2.multiply(w.lum3, _directions32(width, height), dst=w.weighted)
        self.lum = cv2.integral(w.lum, w.lum_sat, sdepth=cv2.CV_64F)
        self.power = cv2.integral(w.power, w.power_sat, sdepth=cv2.CV_64F)
        self.weighted = cv2.integral(w.weighted, w.weighted_sat, sdepth=cv2.CV_64F)
        self.cos_lat = np.cos(latlong_elevations(height))
        self.shape = (height, width)
        if moments:
            # lum, lum v, lum v², lc, lc u, lc u² with lc = lum cos² latitude, written in place.
            m, sat = w.moment_buffers()
            u = (np.arange(width) + 0.5)[None, :] * (2 * np.pi / width)
            v = (np.arange(height) + 0.5)[:, None] * (np.pi / height)
            lum = m[..., 0]
            np.copyto(lum, w.lum)
            np.multiply(lum, v, out=m[..., 1])
            np.multiply(m[..., 1], v, out=m[..., 2])
            np.multiply(lum, (self.cos_lat**2)[:, None], out=m[..., 3])
            np.multiply(m[..., 3], u, out=m[..., 4])
            np.multiply(m[..., 4], u, out=m[..., 5])
            self.sat = cv2.integral(m, sat, sdepth=cv2.CV_64F)

    def box(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        s = self.sat
        return s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]

    def luminous(self, boxes: np.ndarray) -> np.ndarray:
        """Luminous power (M,) of boxes (M, 4)."""
        r0, r1, c0, c1 = boxes.T
        s = self.lum
        return s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]

    def variances(self, boxes: np.ndarray) -> np.ndarray:
        """Power-weighted angular variance (M,) of boxes (M, 4) (the tables need their moments)."""
        r0, r1, c0, c1 = boxes.T
        s = self.sat
        return box_variance(s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0])

    def row_prefix(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """Sums of rows r0..r for every r in (r0, r1): shape (r1 − r0 − 1, layers)."""
        s = self.sat
        r = np.arange(r0 + 1, r1)
        return s[r, c1] - s[r0, c1] - s[r, c0] + s[r0, c0]

    def col_prefix(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        s = self.sat
        c = np.arange(c0 + 1, c1)
        return s[r1, c] - s[r0, c] - s[r1, c0] + s[r0, c0]

    def regions(self, boxes: np.ndarray) -> Regions:
        """Direction, RGB power and solid angle of boxes (M, 4) of rows r0:r1 and columns c0:c1."""
        r0, r1, c0, c1 = boxes.T
        height, width = self.shape

        def query(s: np.ndarray) -> np.ndarray:
            return s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]

        power, weighted = query(self.power), query(self.weighted)
        top, bottom = row_edge_elevations(r0, height), row_edge_elevations(r1, height)
        solid = (np.sin(top) - np.sin(bottom)) * (c1 - c0) * (2 * np.pi / width)
        centre = box_centre_directions((r0, r1), (c0, c1), width, height)  # where a black box points
        norm = np.linalg.norm(weighted, axis=1, keepdims=True)
        directions = np.where(norm > 1e-300, weighted / np.maximum(norm, 1e-300), centre)
        return directions, power, solid


def box_variance(m: np.ndarray) -> np.ndarray:
    """Power-weighted angular variance (rad² × power) of boxes from their moments (…, 6)."""
    lum, lv, lvv, lc, lcu, lcuu = np.moveaxis(m, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        var_v = np.where(lum > 0, lvv - lv * lv / lum, 0.0)
        var_u = np.where(lc > 0, lcuu - lcu * lcu / lc, 0.0)
    return np.maximum(var_v, 0.0) + np.maximum(var_u, 0.0)


def median_split(tables: Tables, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cut each box (M, 4) across its longer side (width scaled by cos latitude) into halves
    of equal luminous power; a box one texel across is cut the other way.

    All the boxes' candidate cuts are scored in one pass: the table gives the power before
    every cut, and a sort by (box, distance from half) puts each box's best cut first.
    """
    s = tables.lum
    height, width = tables.shape
    r0, r1, c0, c1 = boxes.T
    mid_row = np.minimum((r0 + r1) // 2, height - 1)
    tall = (r1 - r0) * np.pi / height >= (c1 - c0) * 2 * np.pi / width * tables.cos_lat[mid_row]
    tall = (tall & (r1 - r0 > 1)) | (c1 - c0 == 1)
    half = 0.5 * (s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0])
    lo = np.where(tall, r0, c0) + 1
    cuts = np.where(tall, r1, c1) - lo
    box = np.repeat(np.arange(len(boxes)), cuts)
    starts = np.concatenate([[0], np.cumsum(cuts)[:-1]])
    k = lo[box] + np.arange(len(box)) - starts[box]
    # Power before a cut at k: s[k, c1] − s[k, c0] − (s[r0, c1] − s[r0, c0]) across rows,
    # s[r1, k] − s[r0, k] − (s[r1, c0] − s[r0, c0]) across columns.
    t = tall[box]
    before = (
        s[np.where(t, k, r1[box]), np.where(t, c1[box], k)]
        - s[np.where(t, k, r0[box]), np.where(t, c0[box], k)]
        - np.where(tall, s[r0, c1] - s[r0, c0], s[r1, c0] - s[r0, c0])[box]
    )
    best = k[np.lexsort((np.abs(before - half[box]), box))[starts]]
    first = np.where(tall[:, None], np.stack([r0, best, c0, c1], 1), np.stack([r0, r1, c0, best], 1))
    second = np.where(tall[:, None], np.stack([best, r1, c0, c1], 1), np.stack([r0, r1, best, c1], 1))
    return first, second


def variance_split(tables: Tables, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cut each box (M, 4) of two or more texels where its halves' variances sum to the least."""
    halves = [variance_split_box(tables, (int(r0), int(r1), int(c0), int(c1))) for r0, r1, c0, c1 in boxes]
    return np.array([a for a, _ in halves]).reshape(-1, 4), np.array([b for _, b in halves]).reshape(-1, 4)


def variance_split_box(tables: Tables, box: Box) -> tuple[Box, Box]:
    """Cut one box of two or more texels where its halves' variances sum to the least, on either axis."""
    r0, r1, c0, c1 = box
    whole = tables.box(*box)
    best: tuple[float, tuple[Box, Box] | None] = (np.inf, None)
    if r1 - r0 > 1:
        upper = tables.row_prefix(*box)
        cost = box_variance(upper) + box_variance(whole - upper)
        k = int(np.argmin(cost))
        best = (cost[k], ((r0, r0 + 1 + k, c0, c1), (r0 + 1 + k, r1, c0, c1)))
    if c1 - c0 > 1:
        left = tables.col_prefix(*box)
        cost = box_variance(left) + box_variance(whole - left)
        k = int(np.argmin(cost))
        if cost[k] < best[0]:
            best = (cost[k], ((r0, r1, c0, c0 + 1 + k), (r0, r1, c0 + 1 + k, c1)))
    assert best[1] is not None  # only boxes of two or more texels are split
    return best[1]
