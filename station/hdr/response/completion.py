"""From a fitted, partly constrained curve to a calibrated table: fill the codes the data did
not constrain, enforce monotonicity, and put the channels on one scale (the camera's own
balance, or a grey patch).
"""

from __future__ import annotations

import numpy as np

from station.core.calibration import InverseResponse, NoiseModel, reference_exposure
from station.core.errors import StationError
from station.core.frames import Bracket
from station.hdr.merge import merge_reference
from station.hdr.response.curves import bridge

__all__ = ["balance_at_reference", "balance_on_patch", "complete"]


def complete(
    log_exposure: np.ndarray, max_code: int, black: float
) -> tuple[np.ndarray, bool, tuple[int, int]]:
    """A full, finite, non-decreasing exposure table from a partly constrained log curve."""
    known = np.nonzero(np.isfinite(log_exposure))[0]
    if known.size < 2:
        raise StationError("the bracket constrained fewer than two codes; it needs more exposure overlap")
    lo, hi = int(known[0]), int(known[-1])
    log_x = bridge(log_exposure)
    was_monotonic = bool(np.all(np.diff(log_x[lo : hi + 1]) >= -1e-9))
    log_x[lo : hi + 1] = np.maximum.accumulate(log_x[lo : hi + 1])
    x = np.exp(log_x - log_x[hi])
    codes = np.arange(max_code + 1, dtype=np.float64)
    out = np.empty(max_code + 1)
    out[lo : hi + 1] = x[lo : hi + 1]
    # Below the data, continue as a power law of (z − black) with the exponent the data
    # show at their dark end: a camera curve is near-gamma there, and a straight line to
    # zero overstated dark codes' exposure by 2× or more.
    head = min(lo + max(int(0.03 * max_code), 2), hi)
    rise = np.log(max(head - black, 0.5)) - np.log(max(lo - black, 0.5))
    gamma = float(np.clip((log_x[head] - log_x[lo]) / rise, 1.0, 4.0)) if rise > 0 else 1.0
    below = np.clip((codes[:lo] - black) / max(lo - black, 0.5), 0.0, 1.0)
    out[:lo] = x[lo] * below**gamma
    if hi < max_code:
        tail = max(hi - max(int(0.03 * max_code), 2), lo)
        slope = (log_x[hi] - log_x[tail]) / max(hi - tail, 1)
        out[hi + 1 :] = np.exp(max(slope, 0.0) * (codes[hi + 1 :] - hi))
    return out, was_monotonic, (lo, hi)


def balance_at_reference(table: np.ndarray) -> np.ndarray:
    """Scale channels to equal exposure at mid grey (:func:`reference_exposure`), keeping green's scale.

    This keeps the camera's own white balance: a neutral surface read at equal codes stays
    neutral. Balancing at each channel's clipping point instead made Memorial violet (blue
    scaled ~50×): a channel that clips in few pixels has an extrapolated, not measured, top.
    """
    reference = reference_exposure(table)
    return table * (reference[1] / reference)


def balance_on_patch(bracket: Bracket, table: np.ndarray, grey: tuple[int, int, int, int]) -> np.ndarray:
    """Scale channels so the patch's merged radiance is neutral, keeping green's scale."""
    x, y, w, h = grey
    height, width = bracket.frames[0].pixels.shape[:2]
    if w <= 0 or h <= 0 or x < 0 or y < 0 or x + w > width or y + h > height:
        raise StationError(f"grey patch {grey} does not lie inside the {width}×{height} image")
    hdr = merge_reference(bracket, InverseResponse(bracket.bit_depth, table), NoiseModel())
    patch = hdr.radiance[y : y + h, x : x + w]
    measured = ~(hdr.saturated | hdr.dark)[y : y + h, x : x + w]
    if not measured.all(axis=-1).any():
        raise StationError(f"grey patch {grey} is saturated or black in every exposure")
    means = np.array([patch[..., c][measured.all(axis=-1)].mean() for c in range(3)])
    return table * (means[1] / means)
