"""Recover a camera's inverse response per channel from an exposure bracket of a static scene.

Methods (``RESPONSE_METHODS``), each fitting one channel's samples:

- ``debevec``: P. Debevec and J. Malik (1997), "Recovering High Dynamic Range Radiance
  Maps from Photographs". The log inverse response g on a grid of code knots, by weighted
  linear least squares with the samples' log radiances eliminated in closed form and a
  smoothness penalty λ (the third difference of g against log code, λ from the
  discrepancy principle), solved in float64 by SVD (``numpy.linalg.lstsq``).
- ``mitsunaga``: T. Mitsunaga and S. Nayar (1999), "Radiometric Self Calibration". A
  polynomial inverse response in a Chebyshev basis on [0, 1] with f(black) = 0 and the known
  exposure ratios, normalised by the data's energy (a generalised eigenproblem); the
  degree (1 to ``max_degree``) is the monotonic fit with the lowest Bayesian information
  criterion on the pairs' residual.
- ``robertson``: M. Robertson, S. Borman and R. Stevenson (2003), "Estimation-theoretic
  approach to dynamic range enhancement using multiple exposures". Alternating maximum
  likelihood updates of radiance and response, smoothed and started from gamma 2.2 (equal
  exposure ratios otherwise leave chains of codes on unrelated scales), every division
  guarded.

Every method knows the black level (:func:`black_level`): processed images may sit on a
pedestal, and a curve fitted as if black were code 0 bends near the bottom.

:func:`recover_response` picks smooth, motion-free sample pixels that cover the code
range, runs a method on each channel, fills codes the data did not constrain (a power
law to the black level below, the end slope above), enforces monotonicity (reporting
whether it had to), and puts the channels on one scale: by a grey patch when given,
else by the camera's own balance (every channel clips at exposure 1, i.e. equal full
wells, with the clipping point measured from pixels that clip between two frames).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from station.core.calibration import InverseResponse, NoiseModel, saturation_code
from station.core.errors import StationError
from station.core.frames import Bracket

__all__ = [
    "RESPONSE_METHODS",
    "ChannelFit",
    "ResponseFit",
    "black_level",
    "cross_exposure_consistency",
    "debevec_1997",
    "mitsunaga_nayar_1999",
    "opencv_response",
    "recover_response",
    "robertson_2003",
    "select_samples",
]

AUTO_SMOOTHNESS = 300.0
AUTO_RESIDUAL_STOPS = 0.005
MAX_KNOTS = 256
DEFAULT_SAMPLES = 20000
"""Codes are grouped onto at most this many knots (linear interpolation between them)."""


@dataclass(frozen=True)
class ChannelFit:
    """One channel's result: log exposure per code (NaN where unconstrained) and its fit residual in stops."""

    log_exposure: np.ndarray
    residual_stops: float
    detail: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ResponseFit:
    """The recovered response with what is needed to judge it."""

    method: str
    response: InverseResponse
    residual_stops: tuple[float, float, float]
    monotonic: tuple[bool, bool, bool]
    constrained_codes: tuple[tuple[int, int], ...]
    samples: int
    white: str
    details: tuple[dict, ...]

    def quality(self) -> dict:
        """The JSON-ready summary stored in calib.json."""
        return {
            "residual_stops": [round(r, 6) for r in self.residual_stops],
            "monotonic": list(self.monotonic),
            "constrained_codes": [list(c) for c in self.constrained_codes],
            "samples": self.samples,
            "white": self.white,
            "details": list(self.details),
        }


def _hat(codes: np.ndarray, max_code: int, black: float = 0.0) -> np.ndarray:
    """Debevec's triangle weight over [black, max]: 0 at the black level and at saturation."""
    z = (codes - black) / (max_code - black)
    w = 1.0 - np.abs(2.0 * z - 1.0)
    return np.where((codes <= black) | (codes >= max_code), 0.0, w)


def _knots(max_code: int) -> np.ndarray:
    return np.linspace(0.0, max_code, min(max_code + 1, MAX_KNOTS))


def _interpolation(codes: np.ndarray, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower knot index and the two linear-interpolation weights of each code."""
    position = codes * (len(knots) - 1) / knots[-1]
    lower = np.clip(np.floor(position).astype(np.int64), 0, len(knots) - 2)
    upper_weight = position - lower
    return lower, 1.0 - upper_weight, upper_weight


def debevec_1997(
    codes: np.ndarray,
    log_t: np.ndarray,
    max_code: int,
    *,
    smoothness: float | None = None,
    black: float = 0.0,
    **_: object,
) -> ChannelFit:
    """g(z) = ln exposure on knots; ``codes`` (N, P) samples × exposures, ``log_t`` (P,) natural logs.

    Debevec & Malik's objective Σ w² (g(z_ij) − ln E_i − ln t_j)² + λ² Σ (w D³g)², with every
    ln E_i eliminated in closed form (it is the weighted mean of g(z_ij) − ln t_j), so the
    normal equations involve only the K knot values and tens of thousands of samples cost
    little. Both terms are means, so λ does not depend on the sample count or bit depth.

    The penalty is on the third difference of g against log code (see
    :func:`_log_code_curvature`). Without ``smoothness`` λ follows the discrepancy
    principle: a first solve at λ₀ = 300 measures the weighted RMS misfit r (stops), and
    the final λ = λ₀ √(1 + r / 0.005): noisy data are smoothed more than clean data.
    """
    if smoothness is not None and not 1e-3 <= smoothness <= 1e7:
        raise StationError(f"smoothness λ={smoothness} is outside 1e-3 to 1e7")
    knots = _knots(max_code)
    k = len(knots)
    weights = _hat(codes, max_code, black)
    keep = (weights > 0).sum(axis=1) >= 2  # a sample seen once says nothing about ratios
    codes, weights = codes[keep], weights[keep]
    if len(codes) == 0:
        raise StationError("no pixel is well exposed in two exposures; the bracket needs more overlap")
    lower, w0, w1 = _interpolation(codes.astype(np.float64), knots)
    share = weights**2 / (weights**2).sum(axis=1, keepdims=True)  # p_ij: how ln E_i averages its views
    normal = np.zeros((k, k))
    rhs = np.zeros(k)
    for chunk in np.array_split(np.arange(len(codes)), max(1, len(codes) // 4000)):
        rows = _projected_rows(lower[chunk], w0[chunk], w1[chunk], weights[chunk], share[chunk], k)
        targets = weights[chunk] * (log_t - (share[chunk] * log_t).sum(axis=1, keepdims=True))
        flat_rows = rows.reshape(-1, k)
        normal += flat_rows.T @ flat_rows
        rhs += flat_rows.T @ targets.reshape(-1)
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
    constrained = _constrained_knots(codes[used], weights[used], knots)
    return ChannelFit(
        _on_codes(np.where(constrained, g, np.nan), knots, max_code),
        residual,
        {"samples": len(codes), "smoothness": round(smoothness, 3)},
    )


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
        weight = smoothness * (_hat(knots[c : c + 1], max_code)[0] + 1e-3) * span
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


def _constrained_knots(used_codes: np.ndarray, weights: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Knots inside the central 98% of the data's weight: the tails hold a few dark, noisy samples."""
    if used_codes.size == 0:
        return np.zeros(len(knots), bool)
    order = np.argsort(used_codes)
    cumulative = np.cumsum(weights[order]) / weights.sum()
    lo = used_codes[order][np.searchsorted(cumulative, 0.01)]
    hi = used_codes[order][min(np.searchsorted(cumulative, 0.99), len(order) - 1)]
    return (knots >= lo) & (knots <= hi)


def _on_codes(values_on_knots: np.ndarray, knots: np.ndarray, max_code: int) -> np.ndarray:
    """Knot values interpolated to every code; NaN stays NaN."""
    if len(knots) == max_code + 1:
        return values_on_knots
    codes = np.arange(max_code + 1, dtype=np.float64)
    lower, w0, w1 = _interpolation(codes, knots)
    return values_on_knots[lower] * w0 + values_on_knots[lower + 1] * w1


def _chebyshev(m: np.ndarray, degree: int) -> np.ndarray:
    """Chebyshev polynomials T_0..T_degree of (2m − 1), shape (…, degree + 1)."""
    return np.polynomial.chebyshev.chebvander(2.0 * m - 1.0, degree)


def mitsunaga_nayar_1999(
    codes: np.ndarray,
    log_t: np.ndarray,
    max_code: int,
    *,
    max_degree: int = 10,
    degree: int | None = None,
    black: float = 0.0,
    **_: object,
) -> ChannelFit:
    """f(M) = Σ c_k T_k(2M − 1) with f(0) = 0, f(1) = 1, from pairs of consecutive exposures."""
    if not 1 <= max_degree <= 15:
        raise StationError(f"polynomial degree up to {max_degree} is outside 1 to 15")
    usable = (codes > 0) & (codes < _clip_code(max_code))
    pairs_i, pairs_j = np.nonzero(usable[:, :-1] & usable[:, 1:])
    if len(pairs_i) < 3:
        raise StationError("too few pixels are well exposed in two consecutive exposures to fit a polynomial")
    m_short = codes[pairs_i, pairs_j] / max_code
    m_long = codes[pairs_i, pairs_j + 1] / max_code
    ratio = np.exp(log_t[pairs_j] - log_t[pairs_j + 1])  # t_short / t_long < 1
    candidates = [degree] if degree is not None else range(1, max_degree + 1)
    used = np.concatenate([codes[pairs_i, pairs_j], codes[pairs_i, pairs_j + 1]])
    inside = _constrained_knots(used, _hat(used, max_code), np.arange(max_code + 1.0))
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


def robertson_2003(
    codes: np.ndarray,
    log_t: np.ndarray,
    max_code: int,
    *,
    iterations: int = 100,
    tolerance: float = 1e-7,
    smoothing: float = 2.0,
    black: float = 0.0,
    **_: object,
) -> ChannelFit:
    """Alternating ML updates of radiance E and response x(z) with Robertson's Gaussian weights.

    Codes linked only through equal exposure ratios form chains whose scales the
    likelihood leaves free, so each response update is smoothed in log exposure by a
    Gaussian of ``smoothing`` knots (0 turns this off, as in the paper).
    """
    knots = _knots(max_code)
    k = len(knots)
    t = np.exp(log_t)
    index = np.rint(codes * (k - 1) / max_code).astype(np.int64)
    z = codes / max_code
    weights = np.exp(-4.0 * (z - 0.5) ** 2 / 0.25)
    weights = np.where((codes <= 0) | (codes >= _clip_code(max_code)), 0.0, weights)
    x = np.maximum((np.clip(knots - black, 0, None) / max_code) ** 2.2, 1e-9)  # a typical gamma start
    counts = np.bincount(index.ravel(), weights=(weights > 0).ravel().astype(float), minlength=k)
    for _ in range(iterations):
        num = (weights * t * x[index]).sum(axis=1)
        den = (weights * t * t).sum(axis=1)
        radiance = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
        target = radiance[:, None] * t
        sums = np.bincount(index.ravel(), weights=(target * (weights > 0)).ravel(), minlength=k)
        updated = np.where(counts > 0, sums / np.where(counts > 0, counts, 1.0), np.nan)
        middle = (
            updated[k // 2] if np.isfinite(updated[k // 2]) and updated[k // 2] > 0 else np.nanmedian(updated)
        )
        if not (np.isfinite(middle) and middle > 0):
            raise StationError("Robertson's iteration found no well-exposed pixels to fit")
        updated = updated / middle
        known = np.isfinite(updated) & (updated > 0)
        filled = np.interp(np.arange(k), np.nonzero(known)[0], updated[known])
        if smoothing > 0:
            filled = _smooth_in_log(filled, smoothing)
        change = np.max(np.abs(np.log(filled[known]) - np.log(np.maximum(x[known], 1e-300))))
        x = filled
        if change < tolerance:
            break
    used = weights > 0
    predicted = np.log(np.maximum(x[index][used], 1e-300))
    observed = np.log(np.maximum((radiance[:, None] * t)[used], 1e-300))
    misfit = predicted - observed
    residual = float(np.sqrt(np.average(misfit**2, weights=weights[used])) / np.log(2)) if used.any() else 0.0
    constrained = _constrained_knots(codes[used], weights[used], knots)
    log_x = np.where(constrained, np.log(np.maximum(x, 1e-300)), np.nan)
    return ChannelFit(_on_codes(_bridge(log_x), knots, max_code), residual)


def _smooth_in_log(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of log x over knots, with the ends held by reflection."""
    radius = int(3 * sigma) + 1
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    log_x = np.log(np.maximum(x, 1e-300))
    padded = np.pad(log_x, radius, mode="reflect", reflect_type="odd")
    return np.exp(np.convolve(padded, kernel, mode="valid"))


def _bridge(log_x: np.ndarray) -> np.ndarray:
    """Fill NaN holes strictly inside the constrained span by linear interpolation."""
    known = np.nonzero(np.isfinite(log_x))[0]
    if known.size < 2:
        return log_x
    out = log_x.copy()
    span = np.arange(known[0], known[-1] + 1)
    out[span] = np.interp(span, known, log_x[known])
    return out


def _clip_code(max_code: int) -> int:
    return saturation_code(int(max_code + 1).bit_length() - 1)


RESPONSE_METHODS: dict[str, Callable[..., ChannelFit]] = {
    "debevec": debevec_1997,
    "mitsunaga": mitsunaga_nayar_1999,
    "robertson": robertson_2003,
}


def black_level(bracket: Bracket) -> tuple[float, float, float]:
    """The code that zero exposure produces, per channel (0 unless the data show a pedestal).

    Scanned or processed images often sit on a pedestal (Memorial's darkest codes are ~17);
    fitting as if black were code 0 bends every curve near the bottom. A pixel at black
    keeps its code (within one step) between the two shortest exposures although they
    differ in exposure, so when at least 1% of pixels do that in the lowest quarter of
    the code range, the median of their codes is the black level.
    """
    first, second = (f.pixels.reshape(-1, 3).astype(np.int64) for f in bracket.frames[:2])
    quarter = bracket.frames[0].max_code // 4
    still = np.all(np.abs(second - first) <= 1, axis=1) & np.all(first < quarter, axis=1)
    if still.mean() < 0.01:
        return (0.0, 0.0, 0.0)
    return tuple(float(np.median(first[still, c])) for c in range(3))  # type: ignore[return-value]


def select_samples(bracket: Bracket, count: int, *, seed: int = 0) -> np.ndarray:
    """Flat pixel indices of up to ``count`` smooth, motion-free pixels spread over the radiance range.

    Smooth: the lowest-gradient half of the middle exposure. Motion-free: codes rise (or
    stay) with exposure in every channel, within 2% of full scale. Informative: at least two
    exposures put the pixel between 2% and 98% of full scale. Spread: candidates are
    binned by the log of their summed codes over the bracket (a proxy for radiance) into
    ``count`` equal-width bins and taken in turn from every non-empty bin, so rare
    brightness levels are sampled as well as the large uniform regions.
    """
    stack = np.stack([f.pixels.astype(np.float32) for f in bracket.frames])  # (P, H, W, 3)
    max_code = bracket.frames[0].max_code
    middle = stack[len(stack) // 2].mean(axis=-1)
    gradient = np.hypot(
        cv2.Sobel(middle, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(middle, cv2.CV_32F, 0, 1, ksize=3)
    )
    smooth = gradient.ravel() <= np.percentile(gradient, 50)
    flat = stack.reshape(len(stack), -1, 3)
    rising = np.all(np.diff(flat, axis=0) >= -0.02 * max_code, axis=(0, 2))
    level = flat.mean(axis=2)
    informative = ((level > 0.02 * max_code) & (level < 0.98 * max_code)).sum(axis=0) >= 2
    candidates = np.nonzero(smooth & rising & informative)[0]
    if candidates.size < 2:
        raise StationError("the bracket has too few smooth, still pixels to calibrate from")
    brightness = np.log1p(flat[:, candidates].sum(axis=(0, 2)))
    edges = np.linspace(brightness.min(), brightness.max() + 1e-9, count + 1)
    which = np.digitize(brightness, edges) - 1
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(candidates.size)
    order = shuffled[np.argsort(which[shuffled], kind="stable")]
    # Rank within each bin, then take rank 0 of every bin, rank 1 of every bin, ...
    starts = np.searchsorted(which[order], which[order], side="left")
    rank = np.arange(order.size) - starts
    chosen = order[np.argsort(rank, kind="stable")][:count]
    return candidates[chosen]


def recover_response(
    bracket: Bracket,
    method: str = "debevec",
    *,
    samples: int | None = None,
    grey: tuple[int, int, int, int] | None = None,
    **options: object,
) -> ResponseFit:
    """Fit the inverse response of ``bracket``'s camera with one of :data:`RESPONSE_METHODS`."""
    if method not in RESPONSE_METHODS:
        raise StationError(f"unknown response method {method!r}; choose one of {', '.join(RESPONSE_METHODS)}")
    if len(bracket.frames) < 2:
        raise StationError(f"{method} needs a bracket of at least two exposures, not {len(bracket.frames)}")
    max_code = bracket.frames[0].max_code
    picked = select_samples(bracket, samples or DEFAULT_SAMPLES)
    log_t = np.log(np.array([f.exposure_s * f.gain for f in bracket.frames]))
    flat = np.stack([f.pixels.reshape(-1, 3)[picked] for f in bracket.frames], axis=1)  # (N, P, 3)
    blacks = black_level(bracket)
    fits = [
        RESPONSE_METHODS[method](flat[..., c].astype(np.int64), log_t, max_code, black=blacks[c], **options)
        for c in range(3)
    ]
    tables, monotonic, ranges = [], [], []
    for fit, black in zip(fits, blacks, strict=True):
        table, was_monotonic, span = _complete(fit.log_exposure, max_code, black)
        tables.append(table)
        monotonic.append(was_monotonic)
        ranges.append(span)
    table = np.stack(tables, axis=1)
    table = table / _saturation_exposure(bracket, table)  # the camera's balance: equal full wells
    white = "camera"
    if grey is not None:
        table = _balance_on_patch(bracket, table, grey)
        white = f"grey patch {list(grey)}"
    if not np.all(np.isfinite(table)):
        raise StationError(
            f"{method} produced a non-finite response; the bracket may not span enough exposure"
        )
    response = InverseResponse(bracket.bit_depth, table)
    return ResponseFit(
        method=method,
        response=response,
        residual_stops=tuple(float(f.residual_stops) for f in fits),  # type: ignore[arg-type]
        monotonic=tuple(monotonic),  # type: ignore[arg-type]
        constrained_codes=tuple(ranges),
        samples=len(picked),
        white=white,
        details=tuple(f.detail for f in fits),
    )


def _complete(
    log_exposure: np.ndarray, max_code: int, black: float
) -> tuple[np.ndarray, bool, tuple[int, int]]:
    """A full, finite, non-decreasing exposure table from a partly constrained log curve."""
    known = np.nonzero(np.isfinite(log_exposure))[0]
    if known.size < 2:
        raise StationError("the bracket constrained fewer than two codes; it needs more exposure overlap")
    lo, hi = int(known[0]), int(known[-1])
    log_x = _bridge(log_exposure)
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


def _saturation_exposure(bracket: Bracket, table: np.ndarray) -> np.ndarray:
    """Per channel, the exposure at which the sensor clips, measured rather than extrapolated.

    A pixel clipped in a longer frame but measured in the shorter one before it had at
    least x(z_short) · t_long / t_short of exposure in the longer one; the lowest such
    values (5th percentile) mark where clipping starts. Putting every channel's clipping
    point at 1 is the camera's own balance when its channels have equal full wells. A
    channel that never clips in the bracket falls back to its (extrapolated) top code.
    """
    clip = saturation_code(bracket.bit_depth)
    max_code = bracket.frames[0].max_code
    channel = np.arange(3)
    found: list[list[np.ndarray]] = [[], [], []]
    for short, long in itertools.pairwise(bracket.frames):
        zs, zl = short.pixels.reshape(-1, 3), long.pixels.reshape(-1, 3)
        exposure = table[zs, channel] * (long.exposure_s * long.gain) / (short.exposure_s * short.gain)
        clipped = (zl >= clip) & (zs > 0.10 * max_code) & (zs < clip) & (exposure > 0)
        for c in range(3):
            found[c].append(exposure[clipped[:, c], c])
    out = table[-1].copy()
    for c in range(3):
        values = np.concatenate(found[c])
        if values.size >= 20 and np.percentile(values, 5) > 0:
            out[c] = np.percentile(values, 5)
    return out


def _balance_on_patch(bracket: Bracket, table: np.ndarray, grey: tuple[int, int, int, int]) -> np.ndarray:
    """Scale channels so the patch's merged radiance is neutral, keeping green's scale."""
    from station.hdr.merge import merge_reference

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


def cross_exposure_consistency(bracket: Bracket, response: InverseResponse) -> tuple[float, float, float]:
    """Per channel, the RMS in stops of (g(Z_a) − g(Z_b)) − log(t_a / t_b) over well-exposed pixel pairs.

    Pairs are the same pixel in consecutive exposures with both codes between 10% and 95% of
    full scale (10% clears black pedestals such as Memorial's ~17 of 255); g = log of the
    inverse response. A perfect response leaves only noise, flare and misregistration.
    """
    max_code = bracket.frames[0].max_code
    log_table = np.log2(np.maximum(response.table, 1e-300))
    channel = np.arange(3)
    errors: list[list[np.ndarray]] = [[], [], []]
    for a, b in itertools.pairwise(bracket.frames):
        za, zb = a.pixels.reshape(-1, 3), b.pixels.reshape(-1, 3)
        low, high = 0.10 * max_code, 0.95 * max_code
        good = (za > low) & (za < high) & (zb > low) & (zb < high)
        diff = (
            log_table[za, channel]
            - log_table[zb, channel]
            - np.log2((a.exposure_s * a.gain) / (b.exposure_s * b.gain))
        )
        for c in range(3):
            errors[c].append(diff[good[:, c], c])
    rms = []
    for c in range(3):
        values = np.concatenate(errors[c]) if errors[c] else np.zeros(0)
        rms.append(float(np.sqrt(np.mean(values**2))) if values.size else float("nan"))
    return tuple(rms)  # type: ignore[return-value]


OPENCV_CALIBRATORS = {"debevec": "createCalibrateDebevec", "robertson": "createCalibrateRobertson"}
"""OpenCV's own response recovery, kept beside ours as the peer that benchmarks and tests compare against."""


def opencv_response(bracket: Bracket, method: str = "debevec") -> InverseResponse:
    """OpenCV's curve for an 8-bit bracket as an InverseResponse (NaN codes zeroed, made monotonic)."""
    if bracket.bit_depth != 8:
        raise StationError(f"OpenCV calibrates 8-bit brackets only, not {bracket.bit_depth}-bit")
    images = [np.ascontiguousarray(f.pixels[..., ::-1]) for f in bracket.frames]
    times = np.array([f.exposure_s * f.gain for f in bracket.frames], np.float32)
    curve = getattr(cv2, OPENCV_CALIBRATORS[method])().process(images, times)[:, 0, ::-1].astype(np.float64)
    curve = np.where(np.isfinite(curve), curve, 0.0)
    curve = np.maximum.accumulate(np.maximum(curve, 1e-12), axis=0)
    return InverseResponse(8, curve / curve[-1])
