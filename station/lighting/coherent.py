"""Temporally coherent point lights: one partition kept from map to map, mended where it went bad.

The live loop re-measures the environment many times a second. Cut afresh, every map's
camera noise moves the median cuts and the variance-minimising cuts by a texel or more, the
lights' directions jump and the point-light paths flicker. :class:`CoherentCut` keeps the
previous partition (the boxes of :data:`~station.lighting.sampling.CUTS`) while it stays
good: a new map only updates each region's RGB power and luminance-weighted direction within
its fixed box, from the same float64 summed-area tables as a fresh cut, so the energy is
conserved exactly as there (the boxes partition the map). A region that went bad is re-split
by its sampler's own cut, paired with merging the two neighbouring regions that together make
a box (the two halves of a cut) and whose merge costs least, so there are always N lights;
untouched lights keep their index.

The rule (e: a region's error; f: ``resplit_factor``; a merge costs the merged region's e):

- e, median cut: N × the region's share of the map's luminous power (1 for every region of a
  perfect cut: its cut's halves held equal power). Variance minimisation: the region's
  power-weighted angular variance over the map's luminous power (rad²).
- A region is bad when its e grew: e > f e⁰, where e⁰ = max(its e when it was made, the mean
  e of the partition when it was cut afresh; for median cut that mean is exactly 1). Each
  region is held to itself because a point brighter than a share (the sun, e ≈ 17 in a fresh
  median cut) can never be balanced and must not set the bar for the rest, and the floor
  keeps a small region's growth from counting while it stays small. The paired merge must
  cost less than the bad region's e.
- Variance minimisation is also bad where e > f × the cheapest merge: its own greedy,
  continued. A fresh partition's worst region is 0.8–1.7× its cheapest merge (sky, panels,
  rainbow), so this holds a mended partition to what a fresh cut of the current map gives:
  a lamp switched on raises the total and makes the rest cheap. Those splits must be paid by
  a merge below e / f, and the halves are checked again, so the new light is cut down.

A region of one texel cannot be split and is never bad. When the bad regions are more than
``recut_share`` of the regions or hold more than that share of the summed e (for median cut:
of the map's light), when mending would take more than ``recut_share`` × N splits, or when a
region whose e grew finds no merge cheaper than itself, the map is cut afresh. The lat-long
grid and the rings are fixed grids already: they need none of this.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.registry import check_choice
from station.lighting.sampling import CUTS
from station.lighting.sampling_tables import Regions, Tables, Workspace

__all__ = [
    "RECUT_SHARE",
    "RESPLIT_FACTOR",
    "RULES",
    "CoherentCut",
    "CutUpdate",
    "Rule",
    "check_recut_share",
    "check_resplit_factor",
]

RESPLIT_FACTOR = 2.0
"""On 3% texel noise no region went bad (the largest e / e⁰ was 1.01 for both samplers, variance
minimisation's largest e over its cheapest merge 1.19); a sun turning 1° a map made about one
re-split a map for median cut, one in ten maps for variance minimisation
(``python -m tests.lighting.test_coherent``)."""
RECUT_SHARE = 0.5
"""Half the regions bad at once: the partition no longer fits the map (another scene)."""


def check_resplit_factor(factor: float) -> float:
    """``factor`` when it is finite and above 1, else the one-sentence error."""
    if not (np.isfinite(factor) and factor > 1):
        raise StationError(f"resplit factor {factor} must be a finite number above 1")
    return factor


def check_recut_share(share: float) -> float:
    """``share`` when it lies in (0, 1], else the one-sentence error."""
    if not (np.isfinite(share) and 0 < share <= 1):
        raise StationError(f"recut share {share} must lie in (0, 1]")
    return share


def _share_error(tables: Tables, boxes: np.ndarray, count: int) -> np.ndarray:
    total = float(tables.lum[-1, -1])
    lum = tables.luminous(boxes)
    return count * lum / total if total > 0 else np.zeros(len(boxes))


def _variance_error(tables: Tables, boxes: np.ndarray, count: int) -> np.ndarray:
    total = float(tables.lum[-1, -1])
    variance = tables.variances(boxes)
    return variance / total if total > 0 else np.zeros(len(boxes))


@dataclass(frozen=True)
class Rule:
    """When a cut sampler's region has gone bad."""

    error: Callable[[Tables, np.ndarray, int], np.ndarray]
    """(tables, boxes (M, 4), N) → each box's error e (M,)."""
    against_merges: bool
    """Whether a region is also bad when its e is over f times the cheapest merge's."""


RULES: dict[str, Rule] = {
    "median-cut": Rule(_share_error, against_merges=False),
    "variance-min": Rule(_variance_error, against_merges=True),
}
"""The rule of each cut sampler, by the names of :data:`~station.lighting.sampling.CUTS`."""


@dataclass(frozen=True)
class CutUpdate:
    """What one map did to the partition."""

    fresh: bool
    """Cut afresh (the first map, a new size, or too much gone bad)."""
    bad: int
    """Regions over their bar when the map came (0 on a fresh cut)."""
    resplit: int
    """Regions re-split, each paired with one merge (0 on a fresh cut)."""


def _areas(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, 1] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 2])


def _pairs(boxes: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (a, b) of usable boxes that share a whole side, and their unions (P, 4).

    In a partition no two boxes share an edge and its ends, so each side's key (the edge's
    line and ends) names at most one box on either side of it: a sort-merge join, O(M log M).
    """
    index = np.flatnonzero(usable)
    r0, r1, c0, c1 = (v.astype(np.int64) for v in boxes[index].T)
    span = int(boxes.max(initial=0)) + 1

    def key(line: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        return (line * span + start) * span + end

    found = []
    for before, after in (  # b right of a (a's c1 is b's c0), b below a (a's r1 is b's r0)
        (key(c1, r0, r1), key(c0, r0, r1)),
        (key(r1, c0, c1), key(r0, c0, c1)),
    ):
        _, ia, ib = np.intersect1d(before, after, assume_unique=True, return_indices=True)
        found.append((index[ia], index[ib]))
    a = np.concatenate([f[0] for f in found])
    b = np.concatenate([f[1] for f in found])
    union = np.stack(
        [
            np.minimum(boxes[a, 0], boxes[b, 0]),
            np.maximum(boxes[a, 1], boxes[b, 1]),
            np.minimum(boxes[a, 2], boxes[b, 2]),
            np.maximum(boxes[a, 3], boxes[b, 3]),
        ],
        axis=1,
    )
    return a, b, union


class CoherentCut:
    """The partition of one cut sampler at one light count, kept between maps of one size.

    Each call takes a map (radiance, solid angles) and returns its regions (directions, RGB
    powers, solid angles) as the sampler does, in a partition mended from the last map's by
    the module's rule; :attr:`last` says what the map did. Not for two threads at once.
    """

    def __init__(
        self,
        method: str,
        count: int,
        resplit_factor: float = RESPLIT_FACTOR,
        recut_share: float = RECUT_SHARE,
    ) -> None:
        self.method = check_choice("cut sampler", method, CUTS)
        self.cut = CUTS[method]
        self.rule = RULES[method]
        self.count = count
        self.resplit_factor = check_resplit_factor(resplit_factor)
        self.recut_share = check_recut_share(recut_share)
        self.shape: tuple[int, int] | None = None
        self.boxes = np.zeros((0, 4), np.int64)
        """The regions, rows r0:r1 and columns c0:c1 of the map, one per light in its order."""
        self.reference = np.zeros(0)
        """Each region's e⁰."""
        self.floor = 0.0
        """The mean e of the fresh partition: the least e⁰."""
        self.last: CutUpdate | None = None

    def __call__(
        self, radiance: np.ndarray, solid: np.ndarray, workspace: Workspace | None = None
    ) -> Regions:
        tables = Tables(radiance, solid, moments=self.cut.moments, workspace=workspace)
        update = self._mend(tables) if self.shape == tables.shape else None
        if update is None:
            self._cut_afresh(tables)
            update = CutUpdate(fresh=True, bad=0, resplit=0)
        self.last = update
        return tables.regions(self.boxes)

    def reset(self) -> None:
        """Forget the partition: the next map is cut afresh."""
        self.shape = None

    def _cut_afresh(self, tables: Tables) -> None:
        boxes = self.cut.boxes(tables, self.count)
        errors = self.rule.error(tables, boxes, self.count)
        self.floor = float(errors.mean()) if len(errors) else 0.0
        self.shape, self.boxes, self.reference = tables.shape, boxes, np.maximum(errors, self.floor)

    def _merges(
        self, tables: Tables, boxes: np.ndarray, usable: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The pairs of usable regions that make a box, their unions and what each merge costs."""
        a, b, union = _pairs(boxes, usable)
        return a, b, union, self.rule.error(tables, union, self.count)

    def _mend(self, tables: Tables) -> CutUpdate | None:
        """Re-split the bad regions in place, or None when the map must be cut afresh."""
        boxes, reference = self.boxes.copy(), self.reference.copy()
        errors = self.rule.error(tables, boxes, self.count)
        f = self.resplit_factor
        splittable = _areas(boxes) > 1
        grown = errors > f * reference
        against = np.zeros(len(boxes), bool)
        if self.rule.against_merges:
            cost = self._merges(tables, boxes, np.ones(len(boxes), bool))[3]
            against = errors > f * (cost.min() if len(cost) else np.inf)
        bad = splittable & (grown | against)
        most = self.recut_share * len(boxes)
        bad_count = int(bad.sum())
        if bad_count > most or errors[bad].sum() > self.recut_share * errors.sum():
            return None
        queue = [(-errors[i], int(i), bool(grown[i])) for i in np.flatnonzero(bad)]
        heapq.heapify(queue)
        kept = ~bad  # regions a merge may take: not bad, not made in this update
        resplit = 0
        while queue:
            _, i, grew = heapq.heappop(queue)
            a, b, union, cost = self._merges(tables, boxes, kept)
            allowed = (cost if grew else f * cost) < errors[i]
            if not allowed.any():
                if not grew:
                    continue  # no merge left pays for this split: it is not bad against them
                return None
            if resplit >= most:
                return None
            k = int(np.argmin(np.where(allowed, cost, np.inf)))
            first, second = self.cut.split(tables, boxes[[i]])
            j, m = int(a[k]), int(b[k])  # the merged pair: the union takes j's index, the second half m's
            boxes[i], boxes[j], boxes[m] = first[0], union[k], second[0]
            made = np.array([i, j, m])
            errors[made] = self.rule.error(tables, boxes[made], self.count)
            reference[made] = np.maximum(errors[made], self.floor)
            kept[made] = False
            resplit += 1
            if self.rule.against_merges:
                for h in (i, m):
                    if _areas(boxes[[h]])[0] > 1:
                        heapq.heappush(queue, (-errors[h], h, False))
        self.boxes, self.reference = boxes, reference
        return CutUpdate(fresh=False, bad=bad_count, resplit=resplit)
