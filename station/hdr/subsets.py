"""How far two merges of overlapping halves of one bracket disagree: a check of the merge's
weights that needs no truth, used to choose them on real captures."""

from __future__ import annotations

import numpy as np

from station.core.calibration import InverseResponse, Noise
from station.core.errors import StationError
from station.core.frames import Bracket
from station.hdr.merge import merge_reference

__all__ = ["subset_disagreement"]


def subset_disagreement(
    bracket: Bracket, response: InverseResponse, noise: Noise, weighting: str
) -> tuple[float, float]:
    """Median and 95th percentile of |log2(a / b)| where both halves measure, a and b being the
    merges of the shorter and the longer half of the bracket's frames, which share the middle one."""
    frames = bracket.frames
    middle = len(frames) // 2
    halves = [Bracket.of(frames[: middle + 1]), Bracket.of(frames[middle:])]
    a, b = (merge_reference(half, response, noise, weighting) for half in halves)
    both = ~(a.saturated | a.dark | b.saturated | b.dark) & (a.radiance > 0) & (b.radiance > 0)
    if not both.any():
        raise StationError("no pixel is measured by both halves of the bracket; they do not overlap")
    stops = np.abs(np.log2(a.radiance[both] / b.radiance[both]))
    return float(np.median(stops)), float(np.percentile(stops, 95))
