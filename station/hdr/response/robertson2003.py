"""M. Robertson, S. Borman and R. Stevenson (2003), "Estimation-theoretic approach to dynamic
range enhancement using multiple exposures".

Alternating maximum likelihood updates of radiance and response, smoothed and started
from gamma 2.2 (equal exposure ratios otherwise leave chains of codes on unrelated
scales), every division guarded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.hdr.response.curves import (
    ChannelFit,
    ChannelSamples,
    bridge,
    clip_code,
    constrained_knots,
    knot_codes,
    on_codes,
)

__all__ = ["RobertsonOptions", "robertson_2003"]


@dataclass(frozen=True)
class RobertsonOptions:
    iterations: int = 100
    tolerance: float = 1e-7
    """Stop when no knot's log exposure moved by more than this."""
    smoothing: float = 2.0
    """The Gaussian's width in knots (0 turns the smoothing off, as in the paper)."""


def robertson_2003(samples: ChannelSamples, options: RobertsonOptions | None = None) -> ChannelFit:
    """Alternating ML updates of radiance E and response x(z) with Robertson's Gaussian weights.

    Codes linked only through equal exposure ratios form chains whose scales the
    likelihood leaves free, so each response update is smoothed in log exposure by a
    Gaussian of ``smoothing`` knots (0 turns this off, as in the paper).
    """
    codes, log_t, max_code, black = samples.codes, samples.log_t, samples.max_code, samples.black
    options = options or RobertsonOptions()
    iterations, tolerance, smoothing = options.iterations, options.tolerance, options.smoothing
    knots = knot_codes(max_code)
    k = len(knots)
    t = np.exp(log_t)
    index = np.rint(codes * (k - 1) / max_code).astype(np.int64)
    z = codes / max_code
    weights = np.exp(-4.0 * (z - 0.5) ** 2 / 0.25)
    weights = np.where((codes <= 0) | (codes >= clip_code(max_code)), 0.0, weights)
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
    constrained = constrained_knots(codes[used], weights[used], knots)
    log_x = np.where(constrained, np.log(np.maximum(x, 1e-300)), np.nan)
    return ChannelFit(on_codes(bridge(log_x), knots, max_code), residual)


def _smooth_in_log(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of log x over knots, with the ends held by reflection."""
    radius = int(3 * sigma) + 1
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    log_x = np.log(np.maximum(x, 1e-300))
    padded = np.pad(log_x, radius, mode="reflect", reflect_type="odd")
    return np.exp(np.convolve(padded, kernel, mode="valid"))
