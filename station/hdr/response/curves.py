"""Curves on a camera's code grid, shared by the response methods: the fit's per-channel
result, Debevec's triangle weight, the knots codes are grouped onto and their linear
interpolation, and the code span the data constrain.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from station.core.calibration import saturation_code

__all__ = [
    "MAX_KNOTS",
    "ChannelFit",
    "ChannelSamples",
    "bridge",
    "clip_code",
    "constrained_knots",
    "hat",
    "interpolation",
    "knot_codes",
    "on_codes",
]

MAX_KNOTS = 256
"""Codes are grouped onto at most this many knots (linear interpolation between them)."""


@dataclass(frozen=True)
class ChannelSamples:
    """What a response method fits one channel to: the codes (N, P) of N sample pixels in P
    exposures, the exposures' natural log times (P,), the top code and the black level."""

    codes: np.ndarray
    log_t: np.ndarray
    max_code: int
    black: float = 0.0


@dataclass(frozen=True)
class ChannelFit:
    """One channel's result: log exposure per code (NaN where unconstrained) and its fit residual in stops."""

    log_exposure: np.ndarray
    residual_stops: float
    detail: dict = field(default_factory=dict)


def hat(codes: np.ndarray, max_code: int, black: float = 0.0) -> np.ndarray:
    """Debevec's triangle weight over [black, max]: 0 at the black level and at saturation."""
    z = (codes - black) / (max_code - black)
    w = 1.0 - np.abs(2.0 * z - 1.0)
    return np.where((codes <= black) | (codes >= max_code), 0.0, w)


def knot_codes(max_code: int) -> np.ndarray:
    return np.linspace(0.0, max_code, min(max_code + 1, MAX_KNOTS))


def interpolation(codes: np.ndarray, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower knot index and the two linear-interpolation weights of each code."""
    position = codes * (len(knots) - 1) / knots[-1]
    lower = np.clip(np.floor(position).astype(np.int64), 0, len(knots) - 2)
    upper_weight = position - lower
    return lower, 1.0 - upper_weight, upper_weight


def constrained_knots(used_codes: np.ndarray, weights: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Knots inside the central 98% of the data's weight: the tails hold a few dark, noisy samples."""
    if used_codes.size == 0:
        return np.zeros(len(knots), bool)
    order = np.argsort(used_codes)
    cumulative = np.cumsum(weights[order]) / weights.sum()
    lo = used_codes[order][np.searchsorted(cumulative, 0.01)]
    hi = used_codes[order][min(int(np.searchsorted(cumulative, 0.99)), len(order) - 1)]
    return (knots >= lo) & (knots <= hi)


def on_codes(values_on_knots: np.ndarray, knots: np.ndarray, max_code: int) -> np.ndarray:
    """Knot values interpolated to every code; NaN stays NaN."""
    if len(knots) == max_code + 1:
        return values_on_knots
    codes = np.arange(max_code + 1, dtype=np.float64)
    lower, w0, w1 = interpolation(codes, knots)
    return values_on_knots[lower] * w0 + values_on_knots[lower + 1] * w1


def bridge(log_x: np.ndarray) -> np.ndarray:
    """Fill NaN holes strictly inside the constrained span by linear interpolation."""
    known = np.nonzero(np.isfinite(log_x))[0]
    if known.size < 2:
        return log_x
    out = log_x.copy()
    span = np.arange(known[0], known[-1] + 1)
    out[span] = np.interp(span, known, log_x[known])
    return out


def clip_code(max_code: int) -> int:
    return saturation_code(int(max_code + 1).bit_length() - 1)
