"""Whether a captured bracket is fit to light the scene, checked before the live loop uses it.

A bracket that fails is discarded with a warning and the last good lighting stays on the
wall. Three faults are caught:

- **stale**: the camera handed over frames of the previous bracket again (the same
  sequence numbers and timestamps);
- **wrong exposure**: a frame's brightness does not follow its recorded exposure. On the
  pixels well exposed in the longer of two neighbouring frames, the ratio of their summed
  linearised values must be within ``EXPOSURE_RATIO_TOLERANCE`` (a factor) of the exposure ratio; a
  frame still carrying the old exposure after a change is off by the whole step;
- **unusable**: every frame saturated, or every frame black, over almost all the image.
"""

from __future__ import annotations

import itertools

import numpy as np

from station.core.calibration import InverseResponse, saturation_code
from station.core.frames import Bracket

__all__ = ["EXPOSURE_RATIO_TOLERANCE", "bracket_problem"]

EXPOSURE_RATIO_TOLERANCE = 1.5
"""A frame pair's brightness ratio may differ from its exposure ratio by this factor
(0.6 stop): well above the noise of a median over thousands of pixels, well under the
2–8× steps of a bracket."""
UNUSABLE_FRACTION = 0.98
"""A bracket whose shortest frame is saturated, or whose longest is black, over this share
of its pixels holds no usable measurement."""
MIN_PAIR_PIXELS = 64
"""Fewer well-exposed pixels in a frame pair than this, and their ratio is not checked."""
MID_RANGE = (0.2, 0.9)
"""The codes, as fractions of the saturation code, that count as well exposed."""


def bracket_problem(bracket: Bracket, previous: Bracket | None, response: InverseResponse) -> str | None:
    """Why ``bracket`` must be discarded, as the end of a sentence, or None when it may be used."""
    if previous is not None:
        old = {(f.sequence, f.timestamp_s) for f in previous.frames}
        if any((f.sequence, f.timestamp_s) in old for f in bracket.frames):
            return "it repeats frames of the previous bracket (stale)"
    saturated = saturation_code(response.bit_depth)
    shortest, longest = bracket.frames[0].pixels, bracket.frames[-1].pixels
    if np.mean(shortest.max(axis=-1) >= saturated) >= UNUSABLE_FRACTION:
        return "even its shortest exposure is saturated almost everywhere"
    black = _black_code(response)
    if np.mean(longest.max(axis=-1) <= black) >= UNUSABLE_FRACTION:
        return "even its longest exposure is black almost everywhere"
    for a, b in itertools.pairwise(bracket.frames):
        ratio = _brightness_ratio(a.pixels, b.pixels, response, saturated)
        if ratio is None:
            continue
        expected = (b.exposure_s * b.gain) / (a.exposure_s * a.gain)
        if not 1 / EXPOSURE_RATIO_TOLERANCE <= ratio / expected <= EXPOSURE_RATIO_TOLERANCE:
            return (
                f"frames at {a.exposure_s:.6g} s and {b.exposure_s:.6g} s differ {ratio:.3g}× in "
                f"brightness, not {expected:.3g}× (a wrong or stale exposure)"
            )
    return None


def _black_code(response: InverseResponse) -> int:
    """The highest code still at the black level (the inverse response's first step)."""
    green = response.table[:, 1]
    return int(np.searchsorted(green, green[0], side="right")) - 1 + 2


def _brightness_ratio(
    a: np.ndarray, b: np.ndarray, response: InverseResponse, saturated: int
) -> float | None:
    """Ratio of summed linearised green values, b over a (b the longer exposure), on the
    pixels that b holds in the middle of its range. Choosing them by b alone and summing
    keeps a's noise from biasing the ratio, which a median of per-pixel ratios near black
    does (it read 1.3 for a true 8 on the fake camera)."""
    ga, gb = a[..., 1].ravel(), b[..., 1].ravel()
    good = (gb >= MID_RANGE[0] * saturated) & (gb <= MID_RANGE[1] * saturated)
    if np.count_nonzero(good) < MIN_PAIR_PIXELS:
        return None
    xa, xb = response.table[ga[good], 1].sum(), response.table[gb[good], 1].sum()
    return float(xb / xa) if xa > 0 else float("inf")
