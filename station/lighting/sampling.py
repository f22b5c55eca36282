"""Reduce a lat-long environment map to point-light regions: pure functions on arrays.

Every sampler takes the map's radiance (H, 2H, 3), its texel solid angles (H, 2H) and a
light count N, and returns ``(directions, power_rgb, solid_angle_sr)``: one unit direction,
one RGB power ∫ L dΩ and one solid angle per region. The regions partition the map, so
the total power equals the map's integral; sums run in float64, in summed-area tables
where a sampler needs them (a float32 table loses a sun of 1e5× the sky). A region's
direction is its luminance-weighted mean direction (its centre when it is black). Each
returns exactly N regions when the map has the texels for them (a region that would hold no
texel is left out, and :class:`~station.lighting.lights.LightsStage` then says so).

- :func:`latlong_grid`: the paper's method (b), a latitude–longitude grid of N cells
  (rows = round(√(N/2)), N split evenly across them); even in front, crowded at the poles.
- :func:`rings`: the paper's method (c), concentric rings on the ball's image around the
  direction back towards the probe camera (+Z), equal steps in image radius sin(θ/2), each
  ring cut into sectors in proportion to its circumference (N in all); even at the rim, sparse
  in front.
- :func:`median_cut`: P. Debevec (2005), "A Median Cut Algorithm for Light Probe Sampling":
  every region is cut across its longer side (width scaled by cos latitude) into two
  halves of equal luminous power, round after round, until there are N.
- :func:`variance_min`: K. Viriyothai and P. Debevec (2009), "Variance Minimization Light
  Probe Sampling": the region of largest power-weighted angular variance is cut where the
  two halves' variances sum to the least, on either axis, until there are N.

The two cut samplers' partitions are exposed as boxes (:data:`CUTS`, :func:`partition`): rows
r0:r1 and columns c0:c1 of the map, one per light in the order the sampler returns them, so
that :meth:`Tables.regions` of ``partition(method, radiance, solid, N)`` is the sampler's
output bit for bit. :mod:`station.lighting.coherent` keeps such a partition from
map to map. The lat-long grid and the rings are fixed partitions already.
"""

from __future__ import annotations

import functools
import heapq
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from station.core.colour import LUMINANCE, LUMINANCE32
from station.core.envmap import (
    box_centre_directions,
    latlong_directions,
    latlong_elevations,
    row_edge_elevations,
)
from station.core.registry import Method, Registry, check_choice

__all__ = [
    "CUTS",
    "SAMPLERS",
    "Cut",
    "Tables",
    "Workspace",
    "latlong_grid",
    "median_cut",
    "median_cut_boxes",
    "median_split",
    "partition",
    "rings",
    "variance_min",
    "variance_min_boxes",
    "variance_split",
]

Regions = tuple[np.ndarray, np.ndarray, np.ndarray]
Box = tuple[int, int, int, int]


@functools.cache
def _directions(width: int, height: int) -> np.ndarray:
    dirs = latlong_directions(width, height).reshape(-1, 3)
    dirs.flags.writeable = False
    return dirs


@functools.cache
def _directions32(width: int, height: int) -> np.ndarray:
    dirs = latlong_directions(width, height).astype(np.float32)
    dirs.flags.writeable = False
    return dirs


def _collect(radiance: np.ndarray, solid: np.ndarray, labels: np.ndarray, count: int) -> Regions:
    """Power, solid angle and weighted direction of each labelled region (labels 0..count-1)."""
    height, width = solid.shape
    dirs = _directions(width, height)
    power = radiance.astype(np.float64).reshape(-1, 3) * solid.reshape(-1, 1)
    lum = power @ LUMINANCE
    flat = labels.reshape(-1)
    sums = np.stack([np.bincount(flat, weights=power[:, c], minlength=count) for c in range(3)], axis=1)
    solid_sums = np.bincount(flat, weights=solid.reshape(-1), minlength=count)
    weighted = np.stack(
        [np.bincount(flat, weights=lum * dirs[:, c], minlength=count) for c in range(3)], axis=1
    )
    plain = np.stack(
        [np.bincount(flat, weights=solid.reshape(-1) * dirs[:, c], minlength=count) for c in range(3)], axis=1
    )
    use = np.where(np.linalg.norm(weighted, axis=1, keepdims=True) > 1e-300, weighted, plain)
    directions = use / np.maximum(np.linalg.norm(use, axis=1, keepdims=True), 1e-300)
    keep = solid_sums > 0
    return directions[keep], sums[keep], solid_sums[keep]


def latlong_grid(radiance: np.ndarray, solid: np.ndarray, count: int) -> Regions:
    """The paper's method (b): one light per cell of a latitude–longitude grid, exactly N cells."""
    height, width = solid.shape
    rows = int(np.clip(round(np.sqrt(count / 2.0)), max(1, -(-count // width)), min(count, height)))
    cols = np.diff((count * np.arange(rows + 1)) // rows)  # N split as evenly as rows allow
    row_of = np.minimum((np.arange(height) * rows) // height, rows - 1)
    cols_of = cols[row_of][:, None]
    col_of = np.minimum((np.arange(width)[None, :] * cols_of) // width, cols_of - 1)
    labels = np.concatenate([[0], np.cumsum(cols)])[row_of][:, None] + col_of
    return _collect(radiance, solid, labels, count)


def _apportion(count: int, shares: np.ndarray) -> np.ndarray:
    """``count`` split in proportion to ``shares``, at least 1 each, summing exactly to ``count``
    (largest remainders; ``count`` ≥ len(shares))."""
    quota = count * shares / shares.sum()
    parts = np.maximum(np.floor(quota).astype(int), 1)
    while parts.sum() > count:  # the floor of 1 took too many: take back where it keeps ≥ 1
        parts[np.argmax(np.where(parts > 1, parts - quota, -np.inf))] -= 1
    parts[np.argsort(parts - quota, kind="stable")[: count - parts.sum()]] += 1
    return parts


def rings(radiance: np.ndarray, solid: np.ndarray, count: int) -> Regions:
    """The paper's method (c): rings of equal ball-image radius around +Z, sectors by circumference."""
    height, width = solid.shape
    dirs = latlong_directions(width, height)
    theta = np.arccos(np.clip(dirs[..., 2], -1.0, 1.0))  # angle from +Z, towards the camera
    radius = np.sin(theta / 2.0)  # the ball-image radius (orthographic), 0 at the centre, 1 at the rim
    n_rings = int(np.clip(round(np.sqrt(count / np.pi)), 1, count))
    sectors = _apportion(count, 2 * np.arange(n_rings) + 1.0)
    ring = np.minimum((radius * n_rings).astype(int), n_rings - 1)
    azimuth = (np.arctan2(dirs[..., 1], dirs[..., 0]) + np.pi) / (2 * np.pi)  # 0..1 around +Z
    offsets = np.concatenate([[0], np.cumsum(sectors)])
    sector = np.minimum((azimuth * sectors[ring]).astype(int), sectors[ring] - 1)
    labels = offsets[ring] + sector
    return _collect(radiance, solid, labels, count)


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
        return _variance(s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0])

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


def _variance(m: np.ndarray) -> np.ndarray:
    """Power-weighted angular variance (rad² × power) of boxes from their moments (…, 6)."""
    lum, lv, lvv, lc, lcu, lcuu = np.moveaxis(m, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        var_v = np.where(lum > 0, lvv - lv * lv / lum, 0.0)
        var_u = np.where(lc > 0, lcuu - lcu * lcu / lc, 0.0)
    return np.maximum(var_v, 0.0) + np.maximum(var_u, 0.0)


def median_cut(
    radiance: np.ndarray, solid: np.ndarray, count: int, workspace: Workspace | None = None
) -> Regions:
    """Debevec's median cut: equal-power boxes in the lat-long map.

    Every box is cut in each round, as in the paper, so N = 2^k gives k rounds; for other N
    the last round cuts only the most powerful boxes. A round is a handful of array
    operations over all its boxes.
    """
    tables = Tables(radiance, solid, moments=False, workspace=workspace)
    return tables.regions(median_cut_boxes(tables, count))


def median_cut_boxes(tables: Tables, count: int) -> np.ndarray:
    """The boxes (M, 4) of :func:`median_cut`'s partition, in its order (M = N where the map allows)."""
    height, width = tables.shape
    boxes = np.array([[0, height, 0, width]])
    while len(boxes) < count:
        r0, r1, c0, c1 = boxes.T
        splittable = (r1 - r0 > 1) | (c1 - c0 > 1)
        if not splittable.any():
            break
        s = tables.lum
        lum = s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]
        candidates = np.flatnonzero(splittable)
        chosen = candidates[np.argsort(-lum[candidates], kind="stable")[: count - len(boxes)]]
        first, second = median_split(tables, boxes[chosen])
        boxes = np.concatenate([np.delete(boxes, chosen, axis=0), first, second])
    return boxes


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


def variance_min(
    radiance: np.ndarray, solid: np.ndarray, count: int, workspace: Workspace | None = None
) -> Regions:
    """Viriyothai and Debevec's variance minimisation: boxes of least power-weighted spread.

    The box of largest variance is cut next, where the two halves' variances sum to the
    least, on either axis.
    """
    tables = Tables(radiance, solid, moments=True, workspace=workspace)
    return tables.regions(variance_min_boxes(tables, count))


def variance_min_boxes(tables: Tables, count: int) -> np.ndarray:
    """The boxes (M, 4) of :func:`variance_min`'s partition, in its order (the tables with moments)."""
    height, width = tables.shape
    boxes: list[tuple[float, int, tuple[int, int, int, int]]] = []
    done: list[tuple[int, int, int, int]] = []
    serial = 0

    def push(box: tuple[int, int, int, int]) -> None:
        nonlocal serial
        r0, r1, c0, c1 = box
        if (r1 - r0) * (c1 - c0) == 1:
            done.append(box)
        else:
            heapq.heappush(boxes, (-float(_variance(tables.box(*box))), serial, box))
            serial += 1

    push((0, height, 0, width))
    while boxes and len(boxes) + len(done) < count:
        _, _, box = heapq.heappop(boxes)
        first, second = _variance_split(tables, box)
        push(first)
        push(second)
    return np.array([b for _, _, b in boxes] + done).reshape(-1, 4)


def variance_split(tables: Tables, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cut each box (M, 4) of two or more texels where its halves' variances sum to the least."""
    halves = [_variance_split(tables, (int(r0), int(r1), int(c0), int(c1))) for r0, r1, c0, c1 in boxes]
    return np.array([a for a, _ in halves]).reshape(-1, 4), np.array([b for _, b in halves]).reshape(-1, 4)


def _variance_split(tables: Tables, box: Box) -> tuple[Box, Box]:
    r0, r1, c0, c1 = box
    whole = tables.box(*box)
    best: tuple[float, tuple[Box, Box] | None] = (np.inf, None)
    if r1 - r0 > 1:
        upper = tables.row_prefix(*box)
        cost = _variance(upper) + _variance(whole - upper)
        k = int(np.argmin(cost))
        best = (cost[k], ((r0, r0 + 1 + k, c0, c1), (r0 + 1 + k, r1, c0, c1)))
    if c1 - c0 > 1:
        left = tables.col_prefix(*box)
        cost = _variance(left) + _variance(whole - left)
        k = int(np.argmin(cost))
        if cost[k] < best[0]:
            best = (cost[k], ((r0, r1, c0, c0 + 1 + k), (r0, r1, c0 + 1 + k, c1)))
    assert best[1] is not None  # only boxes of two or more texels are split
    return best[1]


SAMPLERS: Registry[Callable[..., Regions]] = Registry(
    "light sampler",
    Method("latlong", latlong_grid, "the paper's method (b): a latitude–longitude grid"),
    Method("rings", rings, "the paper's method (c): concentric rings on the ball's image"),
    Method(
        "median-cut",
        median_cut,
        "P. Debevec (2005), A Median Cut Algorithm for Light Probe Sampling",
    ),
    Method(
        "variance-min",
        variance_min,
        "K. Viriyothai and P. Debevec (2009), Variance Minimization Light Probe Sampling",
    ),
)
"""Light samplers by name; the CLI, the settings, the report and the tests read these keys.
Each takes (radiance, solid angles, count) and, the cut samplers, a :class:`Workspace`."""


@dataclass(frozen=True)
class Cut:
    """A cut sampler taken apart: its whole partition, and its cut of single boxes."""

    moments: bool
    """Whether its :class:`Tables` need the moments (variance minimisation does)."""
    boxes: Callable[[Tables, int], np.ndarray]
    """(tables, N) → the partition's boxes (M, 4), in the sampler's order."""
    split: Callable[[Tables, np.ndarray], tuple[np.ndarray, np.ndarray]]
    """(tables, boxes (M, 4) of two or more texels) → their two halves, (M, 4) each, by the sampler's rule."""


CUTS: dict[str, Cut] = {
    "median-cut": Cut(False, median_cut_boxes, median_split),
    "variance-min": Cut(True, variance_min_boxes, variance_split),
}
"""The samplers whose regions are boxes cut from the map, by the names of :data:`SAMPLERS`."""


def partition(
    method: str, radiance: np.ndarray, solid: np.ndarray, count: int, workspace: Workspace | None = None
) -> np.ndarray:
    """The boxes (M, 4) of rows r0:r1 and columns c0:c1 that sampler ``method`` (a key of
    :data:`CUTS`) cuts the map into, one per light and in the order of its lights."""
    cut = CUTS[check_choice("cut sampler", method, CUTS)]
    return cut.boxes(Tables(radiance, solid, moments=cut.moments, workspace=workspace), count)
