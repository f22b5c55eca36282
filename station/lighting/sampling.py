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
that :meth:`~.sampling_tables.Tables.regions` of ``partition(method, radiance, solid, N)`` is
the sampler's output bit for bit. :mod:`station.lighting.coherent` keeps such a partition from
map to map. The lat-long grid and the rings are fixed partitions already. The summed-area
tables and the cuts of boxes that both use are in :mod:`~station.lighting.sampling_tables`.
"""

from __future__ import annotations

import functools
import heapq
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from station.core.colour import LUMINANCE
from station.core.envmap import latlong_directions
from station.core.registry import Method, Registry, check_choice
from station.lighting.sampling_tables import (
    Regions,
    Tables,
    Workspace,
    box_variance,
    median_split,
    variance_split,
    variance_split_box,
)

__all__ = [
    "CUTS",
    "SAMPLERS",
    "Cut",
    "latlong_grid",
    "median_cut",
    "median_cut_boxes",
    "partition",
    "rings",
    "variance_min",
    "variance_min_boxes",
]


@functools.cache
def _directions(width: int, height: int) -> np.ndarray:
    dirs = latlong_directions(width, height).reshape(-1, 3)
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
            heapq.heappush(boxes, (-float(box_variance(tables.box(*box))), serial, box))
            serial += 1

    push((0, height, 0, width))
    while boxes and len(boxes) + len(done) < count:
        _, _, box = heapq.heappop(boxes)
        first, second = variance_split_box(tables, box)
        push(first)
        push(second)
    return np.array([b for _, _, b in boxes] + done).reshape(-1, 4)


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
Each takes (radiance, solid angles, count) and, the cut samplers, a :class:`~.sampling_tables.Workspace`."""


@dataclass(frozen=True)
class Cut:
    """A cut sampler taken apart: its whole partition, and its cut of single boxes."""

    moments: bool
    """Whether its :class:`~.sampling_tables.Tables` need the moments (variance minimisation does)."""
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
