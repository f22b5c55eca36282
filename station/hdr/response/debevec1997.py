"""P. Debevec and J. Malik (1997), "Recovering High Dynamic Range Radiance Maps from Photographs".

The log inverse response g on a grid of code knots, by weighted linear least squares with
the samples' log radiances eliminated in closed form and a smoothness penalty λ (the third
difference of g against log code, λ from the discrepancy principle), solved in float64 by
SVD (``numpy.linalg.lstsq``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.hdr.response.curves import (
    ChannelFit,
    ChannelSamples,
    constrained_knots,
    hat,
    interpolation,
    knot_codes,
    on_codes,
)

__all__ = ["DebevecOptions", "debevec_1997"]

AUTO_SMOOTHNESS = 300.0
AUTO_RESIDUAL_STOPS = 0.005


@dataclass(frozen=True)
class DebevecOptions:
    smoothness: float | None = None
    """λ; None follows the discrepancy principle from λ₀ = 300."""

    def __post_init__(self) -> None:
        if self.smoothness is not None and not 1e-3 <= self.smoothness <= 1e7:
            raise StationError(f"smoothness λ={self.smoothness} is outside 1e-3 to 1e7")


def debevec_1997(samples: ChannelSamples, options: DebevecOptions | None = None) -> ChannelFit:
    """g(z) = ln exposure on knots, from one channel's samples (codes of N pixels × P exposures).

    Debevec & Malik's objective Σ w² (g(z_ij) − ln E_i − ln t_j)² + λ² Σ (w D³g)², with every
    ln E_i eliminated in closed form (it is the weighted mean of g(z_ij) − ln t_j), so the
    normal equations involve only the K knot values and tens of thousands of samples cost
    little. Both terms are means, so λ does not depend on the sample count or bit depth.

    The penalty is on the third difference of g against log code (see
    :func:`_log_code_curvature`). Without a ``smoothness`` option λ follows the discrepancy
    principle: a first solve at λ₀ = 300 measures the weighted RMS misfit r (stops), and
    the final λ = λ₀ √(1 + r / 0.005): noisy data are smoothed more than clean data.
    """
    codes, log_t, max_code, black = samples.codes, samples.log_t, samples.max_code, samples.black
    smoothness = (options or DebevecOptions()).smoothness
    knots = knot_codes(max_code)
    k = len(knots)
    weights = hat(codes, max_code, black)
    keep = (weights > 0).sum(axis=1) >= 2  # a sample seen once says nothing about ratios
    codes, weights = codes[keep], weights[keep]
    if len(codes) == 0:
        raise StationError("no pixel is well exposed in two exposures; the bracket needs more overlap")
    lower, w0, w1 = interpolation(codes.astype(np.float64), knots)
    share = weights**2 / (weights**2).sum(axis=1, keepdims=True)  # p_ij: how ln E_i averages its views
    normal, rhs = _normal_equations(lower, w0, w1, weights, share, log_t, k)
    data_weight = float((weights**2).sum())
    used = weights > 0

    def solve(lam: float) -> tuple[np.ndarray, float]:
        penalty = _log_code_curvature(knots, max_code, lam, black)
        system = normal / data_weight + penalty.T @ penalty / len(penalty)
        system[k // 2, k // 2] += 1.0  # fix the free offset: g(middle) = 0
        g, *_ = np.linalg.lstsq(system, rhs / data_weight, rcond=None)  # SVD: knots without data stay finite
        g_at = g[lower] * w0 + g[lower + 1] * w1
        log_e = (share * (g_at - log_t)).sum(axis=1, keepdims=True)
        misfit = (g_at - log_e - log_t)[used]
        residual = float(np.sqrt(np.average(misfit**2, weights=weights[used])) / np.log(2))
        return g, residual

    if smoothness is None:
        _, first = solve(AUTO_SMOOTHNESS)
        smoothness = AUTO_SMOOTHNESS * float(np.sqrt(1.0 + first / AUTO_RESIDUAL_STOPS))
    g, residual = solve(smoothness)
    constrained = constrained_knots(codes[used], weights[used], knots)
    return ChannelFit(
        on_codes(np.where(constrained, g, np.nan), knots, max_code),
        residual,
        {"samples": len(codes), "smoothness": round(smoothness, 3)},
    )


def _normal_equations(
    lower: np.ndarray,
    w0: np.ndarray,
    w1: np.ndarray,
    weights: np.ndarray,
    share: np.ndarray,
    log_t: np.ndarray,
    k: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The data term's normal equations (k × k, k) over the knots, summed in chunks of samples."""
    normal = np.zeros((k, k))
    rhs = np.zeros(k)
    for chunk in np.array_split(np.arange(len(lower)), max(1, len(lower) // 4000)):
        rows = _projected_rows(lower[chunk], w0[chunk], w1[chunk], weights[chunk], share[chunk], k)
        targets = weights[chunk] * (log_t - (share[chunk] * log_t).sum(axis=1, keepdims=True))
        flat_rows = rows.reshape(-1, k)
        normal += flat_rows.T @ flat_rows
        rhs += flat_rows.T @ targets.reshape(-1)
    return normal, rhs


def _log_code_curvature(knots: np.ndarray, max_code: int, smoothness: float, black: float) -> np.ndarray:
    """Rows λ w(z) of the third difference of g against u = ln(z − black), over knots.

    Measured against log code above the black level (the code of zero exposure, see
    :func:`black_level`), a gamma curve g = γ ln(z − black) + c is a straight line, so the
    penalty leaves a camera's power-law shape alone. Equal exposure ratios leave g
    undetermined up to a wiggle periodic in log exposure; the third difference damps
    such wiggles while letting a filmic shoulder keep its steadily changing curvature
    (a second difference bent the shoulders and left more wiggle on the fake's curves).
    """
    u = np.log(np.maximum(knots - black, 0.5))
    k = len(knots)
    first = max(2, int(np.searchsorted(knots, black + 1.0)) + 1)  # u is flat at and below black
    second = np.zeros((k - 1 - first, k))
    for r, c in enumerate(range(first, k - 1)):
        left, right = u[c] - u[c - 1], u[c + 1] - u[c]
        span = 0.5 * (left + right)
        weight = smoothness * (hat(knots[c : c + 1], max_code)[0] + 1e-3) * span
        second[r, c - 1] = weight / left
        second[r, c] = -weight * (1.0 / left + 1.0 / right)
        second[r, c + 1] = weight / right
    second *= (k - 1) / 255.0
    return second[1:] - second[:-1]


def _projected_rows(lower, w0, w1, weights, share, k) -> np.ndarray:
    """Rows w_ij (B_ij − Σ_l p_il B_il) of the eliminated system, dense over knots: (n, P, k)."""
    n, p = lower.shape
    basis = np.zeros((n, p, k))
    i = np.arange(n)[:, None]
    j = np.arange(p)[None, :]
    np.add.at(basis, (i, j, lower), w0)
    np.add.at(basis, (i, j, lower + 1), w1)
    mean = np.einsum("np,npk->nk", share, basis)
    return weights[..., None] * (basis - mean[:, None, :])
