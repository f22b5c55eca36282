"""T. Mitsunaga and S. Nayar (1999), "Radiometric Self Calibration".

A polynomial inverse response in a Chebyshev basis on [0, 1] with f(black) = 0 and the
known exposure ratios, normalised by the data's energy (a generalised eigenproblem); the
degree (1 to ``max_degree``) is the monotonic fit with the lowest Bayesian information
criterion on the pairs' residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.hdr.response.curves import ChannelFit, ChannelSamples, clip_code, constrained_knots, hat

__all__ = ["MitsunagaOptions", "mitsunaga_nayar_1999"]


@dataclass(frozen=True)
class MitsunagaOptions:
    max_degree: int = 10
    """The highest polynomial degree tried."""
    degree: int | None = None
    """One degree to fit instead of choosing one."""

    def __post_init__(self) -> None:
        if not 1 <= self.max_degree <= 15:
            raise StationError(f"polynomial degree up to {self.max_degree} is outside 1 to 15")


def mitsunaga_nayar_1999(samples: ChannelSamples, options: MitsunagaOptions | None = None) -> ChannelFit:
    """f(M) = Σ c_k T_k(2M − 1) with f(0) = 0, f(1) = 1, from pairs of consecutive exposures."""
    codes, log_t, max_code, black = samples.codes, samples.log_t, samples.max_code, samples.black
    options = options or MitsunagaOptions()
    max_degree, degree = options.max_degree, options.degree
    usable = (codes > 0) & (codes < clip_code(max_code))
    pairs_i, pairs_j = np.nonzero(usable[:, :-1] & usable[:, 1:])
    if len(pairs_i) < 3:
        raise StationError("too few pixels are well exposed in two consecutive exposures to fit a polynomial")
    m_short = codes[pairs_i, pairs_j] / max_code
    m_long = codes[pairs_i, pairs_j + 1] / max_code
    ratio = np.exp(log_t[pairs_j] - log_t[pairs_j + 1])  # t_short / t_long < 1
    candidates = [degree] if degree is not None else range(1, max_degree + 1)
    used = np.concatenate([codes[pairs_i, pairs_j], codes[pairs_i, pairs_j + 1]])
    inside = constrained_knots(used, hat(used, max_code), np.arange(max_code + 1.0))
    span = np.linspace(inside.argmax(), max_code - inside[::-1].argmax(), 257) / max_code
    fits = []
    for d in candidates:
        coefficients = _constrained_fit(m_short, m_long, ratio, d, black / max_code)
        rising = bool(np.all(np.diff(_chebyshev(span, d) @ coefficients) > 0))
        fits.append((d, coefficients, _ratio_residual(coefficients, d, m_short, m_long, ratio), rising))
    pool = [f for f in fits if f[3]] or fits
    best = min(f[2] for f in pool)
    n = len(m_long)
    # The Bayesian information criterion: an extra coefficient must earn ln(n) in n·ln(RSS).
    d, coefficients, residual, _ = min(
        pool, key=lambda f: n * np.log(max(f[2], 1e-12) ** 2) + f[0] * np.log(n)
    )
    exposure = _chebyshev(np.arange(max_code + 1) / max_code, d) @ coefficients
    with np.errstate(divide="ignore", invalid="ignore"):
        log_exposure = np.where(inside & (exposure > 0), np.log(exposure), np.nan)
    return ChannelFit(log_exposure, residual, {"degree": d, "best_residual_stops": best})


def _chebyshev(m: np.ndarray, degree: int) -> np.ndarray:
    """Chebyshev polynomials T_0..T_degree of (2m − 1), shape (…, degree + 1)."""
    return np.polynomial.chebyshev.chebvander(2.0 * m - 1.0, degree)


def _pair_weights(m_short: np.ndarray, m_long: np.ndarray) -> np.ndarray:
    """How much a pair's ratio is trusted: Debevec's hat at both codes (dark codes are noise)."""
    return (1.0 - np.abs(2.0 * m_short - 1.0)) * (1.0 - np.abs(2.0 * m_long - 1.0))


def _constrained_fit(
    m_short: np.ndarray, m_long: np.ndarray, ratio: np.ndarray, degree: int, m_black: float
) -> np.ndarray:
    """Chebyshev coefficients of f, f(m_black) = 0, minimising Σ t² (f(M_s) − R f(M_l))² / Σ t² f(M_l)².

    The data equations are homogeneous, so f ≡ 0 would satisfy them; normalising by the
    data's own energy (a generalised eigenproblem, solved through a Cholesky factor)
    rather than by one pinned point keeps the fit from collapsing over the data range.
    Rows are divided by f(M_l) of the previous pass, so each pair counts by its relative
    error, over three passes; the result is scaled so that max f over the data is 1.
    """
    _, _, vt = np.linalg.svd(_chebyshev(np.array([m_black]), degree))
    null = vt[1:].T  # coefficients with f(black) = 0
    trust = _pair_weights(m_short, m_long)
    short_basis, long_basis = _chebyshev(m_short, degree) @ null, _chebyshev(m_long, degree) @ null
    level = np.ones(len(m_long))
    coefficients = null[:, 0]
    for _ in range(3):
        scale = (trust / np.maximum(level, 1e-6))[:, None]
        a = (short_basis - ratio[:, None] * long_basis) * scale
        # Whiten by the SVD of the normalising rows (dropping directions they do not see),
        # then the smallest right singular vector minimises the ratio of the two energies.
        _, sigma, vt_b = np.linalg.svd(long_basis * scale, full_matrices=False)
        keep = sigma > sigma[0] * 1e-10
        whiten = vt_b[keep].T / sigma[keep]
        _, _, vt_a = np.linalg.svd(a @ whiten, full_matrices=False)
        coefficients = null @ (whiten @ vt_a[-1])
        level = _chebyshev(m_long, degree) @ coefficients
        if np.median(level) < 0:
            coefficients, level = -coefficients, -level
        peak = max(float(level.max()), 1e-300)
        coefficients, level = coefficients / peak, level / peak
    return coefficients


def _ratio_residual(coefficients, degree, m_short, m_long, ratio) -> float:
    """Trust-weighted RMS of the pairs' log2 ratio errors, in stops."""
    f_short = _chebyshev(m_short, degree) @ coefficients
    f_long = _chebyshev(m_long, degree) @ coefficients
    ok = (f_short > 0) & (f_long > 0)
    if not ok.any():
        return np.inf
    error = np.log2(f_short[ok] / f_long[ok]) - np.log2(ratio[ok])
    trust = _pair_weights(m_short[ok], m_long[ok])
    return float(np.sqrt(np.sum(trust * error**2) / np.sum(trust)))
