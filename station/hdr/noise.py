"""How noisy each code of a camera is, read off one bracket, for cameras nothing measured
(``files://``, ``replay://``).

The merge's inverse-variance weights and its noise floor need to know how far one frame's
estimate at code z can be trusted. An assumed sensor model (10 000 e- full well, 5 e- read
noise) gave a worse median disagreement between merges of overlapping halves of Memorial
than hat weights did. Shot and read noise alone, fitted to the bracket, said Memorial's film
grain was nearly noiseless (~95 000 e-) and trusted the codes just above its black pedestal,
where the frames disagree far more than any sensor noise explains. So the fit here has a
third term, a relative error that no exposure removes (response error, flare, grain), and it
is fitted to how much the bracket's consecutive frames actually disagree.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np

from station.core.calibration import CodeNoise, InverseResponse, saturation_code
from station.core.errors import StationError
from station.core.frames import Bracket
from station.hdr.response.samples import black_level

__all__ = ["noise_from_bracket"]

BINS = 32
"""Pixels of each frame pair and channel are grouped into this many bins of equal count by radiance."""
MIN_PIXELS = 30
"""Pixels a bin needs, at the least."""


def noise_from_bracket(bracket: Bracket, response: InverseResponse) -> CodeNoise:
    """The relative variance of one frame's exposure estimate at every code, per channel.

    With x̃ the code's exposure as a fraction of the channel's top, the relative variance is
    v(z) = a / x̃ + b / x̃² + c + (1/12 + σ_z²)(dx/dz / x)²: shot noise, read noise, a relative
    error, and rounding plus the code noise σ_z measured at black, both known from the table.
    A pixel read at z_a and z_b in consecutive frames gives two estimates whose log ratio d
    has variance v(z_a) + v(z_b). Each frame pair's median d is removed (a wrong exposure
    time shifts the whole frame and is not noise); a robust variance per bin of radiance
    gives one equation, and a, b, c ≥ 0 follow by least squares on relative residuals.
    Codes of zero exposure never carry weight.
    """
    table = response.table
    scaled = table / np.maximum(table[-1], 1e-300)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inverse = np.where(scaled > 0, 1.0 / scaled, np.inf)
        slope = np.where(table > 0, (np.gradient(table, axis=0) / table) ** 2, np.inf)
    known = slope * (1.0 / 12.0 + _code_noise_at_black(bracket) ** 2)  # rounding and the code noise
    variance = np.empty_like(table)
    for c in range(3):
        rows = list(_rows(bracket, response, c, inverse[:, c], known[:, c]))
        if len(rows) < 3:
            raise StationError("too few pixels are measured in two consecutive frames to gauge the noise")
        a, b, rel = _fit(np.array(rows))
        with np.errstate(invalid="ignore", over="ignore"):
            variance[:, c] = a * inverse[:, c] + b * inverse[:, c] ** 2 + rel + known[:, c]
    variance = np.where(np.isfinite(variance), np.maximum(variance, 1e-12), np.inf)
    return CodeNoise(variance)


def _code_noise_at_black(bracket: Bracket) -> np.ndarray:
    """Per channel, the spread in codes (σ) of pixels that read black in the two shortest frames.

    Near black the noise is additive in codes (read noise, grain, a scanner's pedestal):
    a pixel of no exposure can read a few codes above black, and x(z) of such a code is no
    estimate of it. The bulk fit cannot see this (such pixels are few), so it is measured
    here and added as σ_z · dx/dz; on Memorial it is 0.8–1.6 codes, and it keeps codes within
    ~10 of its pedestal from passing for signal.
    """
    blacks = black_level(bracket)
    first, second = (f.pixels.reshape(-1, 3).astype(np.float64) for f in bracket.frames[:2])
    spread = np.zeros(3)
    for c in range(3):
        dark = (first[:, c] < blacks[c] + 4) & (second[:, c] < blacks[c] + 4)
        if dark.sum() >= MIN_PIXELS:
            spread[c] = np.std(first[dark, c] - second[dark, c]) / np.sqrt(2)
    return spread


def _rows(
    bracket: Bracket, response: InverseResponse, c: int, inverse: np.ndarray, known: np.ndarray
) -> Iterator[tuple[float, float, float, float]]:
    """(mean 1/x̃ summed over both frames, the same of 1/x̃², mean square of d less the known part, pixels)
    per bin of radiance, for every pair of consecutive frames.

    Pixels are binned by their radiance estimate from both frames, not by either code:
    choosing pixels by the codes they read would choose their noise too.
    """
    clip = saturation_code(response.bit_depth)
    log_x = np.log(np.maximum(response.table[:, c], 1e-300))
    for a, b in itertools.pairwise(bracket.frames):
        za, zb = a.pixels[..., c].ravel(), b.pixels[..., c].ravel()
        use = (za < clip) & (zb < clip) & np.isfinite(inverse[za]) & np.isfinite(inverse[zb])
        za, zb = za[use], zb[use]
        if za.size < MIN_PIXELS * BINS:
            continue
        d = log_x[zb] - log_x[za]
        d = d - np.median(d)
        level = log_x[zb] + log_x[za]
        edges = np.quantile(level, np.linspace(0, 1, BINS + 1))
        which = np.clip(np.searchsorted(edges, level, side="right") - 1, 0, BINS - 1)
        for k in range(BINS):
            cell = which == k
            if cell.sum() < MIN_PIXELS:
                continue  # codes so coarse that many pixels share one level
            part = d[cell]
            # About the pair's median, not the bin's: a response that is wrong at some codes makes
            # the frames disagree there, and the weights should see it. Robust: moving pixels
            # are not noise.
            spread = 1.4826 * np.median(np.abs(part))
            square = spread**2 if spread > 0 else float(np.mean(part**2))  # rounding can tie the median
            excess = square - float(np.mean(known[za[cell]] + known[zb[cell]]))
            if excess > 0:
                shot = float(np.mean(inverse[za[cell]] + inverse[zb[cell]]))
                read = float(np.mean(inverse[za[cell]] ** 2 + inverse[zb[cell]] ** 2))
                yield shot, read, excess, float(cell.sum())


def _fit(rows: np.ndarray) -> tuple[float, float, float]:
    """a, b, c ≥ 0 minimising Σ n·((a·s + b·r + 2c − e) / e)²: the best of the sign-feasible subsets."""
    shot, read, excess, pixels = rows.T
    weight = np.sqrt(pixels) / excess
    design = np.stack([shot, read, np.full_like(shot, 2.0)], axis=1) * weight[:, None]
    target = excess * weight
    best: tuple[float, np.ndarray] = (np.inf, np.zeros(3))
    for subset in itertools.product((False, True), repeat=3):
        keep = np.array(subset)
        if not keep.any():
            continue
        solution = np.zeros(3)
        solution[keep], *_ = np.linalg.lstsq(design[:, keep], target, rcond=None)
        if np.all(solution >= 0):
            cost = float(np.sum((design @ solution - target) ** 2))
            if cost < best[0]:
                best = (cost, solution)
    a, b, rel = best[1]
    return float(a), float(b), float(rel)
