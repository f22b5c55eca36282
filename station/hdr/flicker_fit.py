"""The flicker fit of :mod:`station.hdr.flicker`: frames reduced to sub-sampled green codes,
and the weighted least-squares fit of their modulation per block of the image.

Split out of :mod:`station.hdr.flicker` so that module keeps what callers use (the report,
the detectors, exposures and averaging) and this one the numerics behind it.

Only part of a scene may flicker (one lamp among daylight), so the fit is local: the image is
cut into a coarse grid of blocks (:data:`~station.hdr.flicker.GRID`), and in each block the
green channel of every (sub-sampled) pixel is linearised by the calibrated inverse response
and divided by exposure × gain: a radiance estimate per frame. A pixel counts at an exposure
only when it is well exposed (:data:`WELL_EXPOSED`) in *every* frame of that exposure in the
window, so flicker never moves a pixel in or out. Its log radiance is then fitted as

    log r(p, i) = log R_p + a_k u_i + c_k v_i + noise      (one R_p per pixel, one (a, c) per block k)

by weighted linear least squares (a fixed effect per pixel; weights ∝ the pixel's exposure,
i.e. inverse shot-noise variance), with (u, v) from :func:`modulation_regressors`. Both kinds
of evidence enter: the same exposure at different lamp phases over the window, and one pixel
at two exposures that see different shares S of the modulation (the only evidence when the
flicker is locked to the frame rate, 120 Hz at 30 fps). The depth of a block is
m = √(a² + c²), its phase φ = atan2(c, a), and its significance z = √(βᵀ Cov⁻¹ β), the
smaller of two: with Cov for independent pixels (σ² from the residuals), and with Cov
clustered by frame (a gain or exposure wobble shared by a frame's pixels is not taken for
independent evidence). A small ridge (:data:`RIDGE`) keeps a direction of (a, c) that the
window barely sees at 0. A block flickers when z ≥ :data:`MIN_SIGNIFICANCE` and
m ≥ :data:`MIN_DEPTH`.

The fit trusts the recorded exposure times, the timestamps (exposure start; 1 ms of jitter is
36° of phase at 100 Hz) and the calibration: a constant error in one exposure's time looks,
to the cross-exposure part, like modulation locked to the frame rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from station.core.calibration import InverseResponse, saturation_code
from station.core.errors import StationError
from station.core.frames import Frame

__all__ = [
    "MAX_SAMPLES",
    "MIN_DEPTH",
    "MIN_SIGNIFICANCE",
    "RIDGE",
    "WELL_EXPOSED",
    "BlockDesign",
    "FlickerFit",
    "Sample",
    "block_ids",
    "modulation_regressors",
    "reduce_frame",
    "sample_stride",
]

MIN_SIGNIFICANCE = 6.0
"""A block flickers only when its depth is this many standard errors: with 2 × 256 block fits
a window, pure noise (a χ²₂ tail, e^(−z²/2) = 1.5e-8 a fit) passes it about once in 10⁵
windows; over 100 still windows of the tests the largest z was 4.4."""
MIN_DEPTH = 0.02
"""And only when its depth is at least this: 2% modulation changes no lighting noticeably."""
WELL_EXPOSED = (0.2, 0.9)
"""Codes, as fractions of the saturation code, at which a pixel's reading is used."""
MAX_SAMPLES = 40_000
"""The image is sub-sampled by a whole stride to at most about this many pixels."""
RIDGE = 1e-4
"""Ridge on the fit, as a variance of the regressors (u, v) per unit weight: a block whose
pixels see them vary by much less than 1% rms in some direction reports no modulation along it
(without it, numerically singular blocks reported depths of 1e11)."""


# --- the model ------------------------------------------------------------------------------


def modulation_regressors(timestamp_s: np.ndarray, exposure_s: np.ndarray, hz: float) -> np.ndarray:
    """(u, v) per frame, shape (n, 2): the window-averaged modulation of a lamp
    1 + m sin(ωt + φ) over [t, t + T] is a·u + c·v with a = m cos φ, c = m sin φ.

    The phase is taken as 2π·frac(f·t_mid), which keeps its precision at any clock value."""
    t = np.asarray(timestamp_s, dtype=np.float64)
    T = np.asarray(exposure_s, dtype=np.float64)
    # frac(f·t) + f·T/2 in periods: f·t alone can be ~1e7 on a monotonic clock.
    turns = np.mod(hz * t, 1.0) + 0.5 * hz * T
    theta = 2.0 * np.pi * np.mod(turns, 1.0)
    s = np.sinc(hz * T)  # np.sinc(x) = sin(πx)/(πx) = sin(ωT/2)/(ωT/2)
    return np.stack([s * np.sin(theta), s * np.cos(theta)], axis=-1)


def block_ids(shape: tuple[int, int], grid: tuple[int, int]) -> np.ndarray:
    """The block (row-major, of ``grid`` rows × columns) of every pixel of an image of ``shape``
    (H, W): pixel row r lies in block row r·rows // H, and the same for columns."""
    h, w = shape
    rows, cols = grid
    by_row = np.arange(h) * rows // h
    by_col = np.arange(w) * cols // w
    return by_row[:, None] * cols + by_col[None, :]


@dataclass(frozen=True)
class FlickerFit:
    """One frequency's fit over the blocks: arrays of shape ``grid``, NaN where a block held
    too little to fit (``significance`` 0 there)."""

    frequency_hz: float
    depth: np.ndarray
    """m per block (a block mixing lamp and daylight: the mixed depth)."""
    phase_rad: np.ndarray
    """φ per block, in (−π, π]: the lamp's brightness is 1 + m sin(2πf·t + φ), t the frames' clock."""
    significance: np.ndarray
    """z = √(βᵀ Cov⁻¹ β), depth in standard errors."""
    flickering: np.ndarray
    """Blocks with z ≥ MIN_SIGNIFICANCE and m ≥ MIN_DEPTH."""

    @property
    def evidence(self) -> float:
        """Σ z² over the flickering blocks: how the report picks its frequency."""
        return float(np.sum(np.where(self.flickering, self.significance, 0.0) ** 2))

    def log_modulation(self, timestamp_s: float, exposure_s: float) -> np.ndarray:
        """log of the predicted brightness factor per block (grid shape) of a frame exposed from
        ``timestamp_s`` for ``exposure_s``; 0 in blocks that do not flicker."""
        x = modulation_regressors(np.array([timestamp_s]), np.array([exposure_s]), self.frequency_hz)[0]
        a = self.depth * np.cos(self.phase_rad)
        c = self.depth * np.sin(self.phase_rad)
        return np.where(self.flickering, a * x[0] + c * x[1], 0.0)


# --- the fit --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sample:
    """A frame reduced to what the fit needs: sub-sampled green codes and its settings."""

    codes: np.ndarray
    exposure_s: float
    gain: float
    timestamp_s: float
    key: tuple[int, float]


def sample_stride(shape: tuple[int, int]) -> int:
    """The whole stride that sub-samples an image of ``shape`` to at most about :data:`MAX_SAMPLES` pixels."""
    return max(1, math.ceil(math.sqrt(shape[0] * shape[1] / MAX_SAMPLES)))


def reduce_frame(frame: Frame, stride: int) -> Sample:
    """``frame``'s green codes, every ``stride``-th row and column, with its settings."""
    if frame.pixels.ndim != 3 or frame.pixels.shape[2] != 3:
        raise StationError(f"frame {frame.sequence} has shape {frame.pixels.shape}, not (H, W, 3)")
    codes = np.ascontiguousarray(frame.pixels[::stride, ::stride, 1]).ravel()
    return Sample(codes, frame.exposure_s, frame.gain, frame.timestamp_s, (frame.sequence, frame.timestamp_s))


class BlockDesign:
    """The data of one window, sorted by block, shared by the fits at each frequency.

    Sums over a block's pixels are taken per frame as well as in all, so the covariance
    clustered by frame needs no (frames × pixels) residual array: with x̃ = x_i − x̄_p and
    ỹ = y − ȳ_p, a frame's score Σ_p w x̃ (ỹ − x̃ᵀβ) expands into x_i, x̄_p and the sums
    Σ_p w, Σ_p w ỹ, Σ_p w x̄_p, Σ_p w ỹ x̄_p, Σ_p w x̄_p x̄_pᵀ.
    """

    def __init__(
        self,
        samples: Sequence[Sample],
        shape: tuple[int, int],
        response: InverseResponse,
        grid: tuple[int, int],
    ) -> None:
        stride = sample_stride(shape)
        codes = np.stack([s.codes for s in samples])  # (n, P)
        self.timestamp_s = np.array([s.timestamp_s for s in samples])
        self.exposure_s = np.array([s.exposure_s for s in samples])
        scale = self.exposure_s * np.array([s.gain for s in samples])
        saturated = saturation_code(response.bit_depth)
        lo, hi = (int(np.ceil(f * saturated)) for f in WELL_EXPOSED)
        ok = (codes >= lo) & (codes <= hi) & (response.table[:, 1][codes] > 0)
        # A pixel counts at an exposure only where every frame of it is well exposed; only
        # pixels counted in two frames or more carry anything (the rest are dropped here).
        _, group = np.unique(np.round(np.log(scale), 9), return_inverse=True)
        counted = np.zeros_like(ok)
        for g in range(int(group.max()) + 1):
            rows = group == g
            counted[rows] = ok[rows].all(axis=0)
        keep = np.flatnonzero(counted.sum(axis=0) >= 2)
        blocks = block_ids(shape, grid)[::stride, ::stride].ravel()[keep]
        order = np.argsort(blocks, kind="stable")
        self.blocks = blocks[order]
        self.grid = grid
        self.starts = np.searchsorted(self.blocks, np.arange(grid[0] * grid[1]))
        self.counts = np.diff(np.append(self.starts, len(self.blocks)))
        codes, counted = codes[:, keep[order]], counted[:, keep[order]]
        exposure = response.table[:, 1][codes]  # (n, P)
        # The weight of a pixel at an exposure is its mean exposure there: the inverse
        # shot-noise variance of its log.
        w = np.zeros_like(exposure)
        full = response.table[saturated, 1]
        for g in range(int(group.max()) + 1):
            rows = group == g
            w[rows] = np.where(counted[rows], exposure[rows].mean(axis=0) / full, 0.0)
        y = np.where(w > 0, np.log(np.where(exposure > 0, exposure, 1.0) / scale[:, None]), 0.0)
        self.w = w
        self.total = w.sum(axis=0)  # (P,), all > 0
        ybar = (w * y).sum(axis=0) / self.total
        self.dy = np.where(w > 0, w * (y - ybar), 0.0)  # w ỹ, (n, P)
        self.syy = self._by_block(((self.dy * (y - ybar)).sum(axis=0))[None, :])[0]  # Σ w ỹ², (K,)
        self.w_k = self._by_block(w)  # Σ_p w per frame, (n, K)
        self.dy_k = self._by_block(self.dy)  # Σ_p w ỹ per frame
        self.weight_k = self.w_k.sum(axis=0)
        observations = self._by_block((w > 0).astype(float)).sum(axis=0)
        self.dof = np.maximum(observations - self.counts - 2, 1.0)

    def _by_block(self, values: np.ndarray) -> np.ndarray:
        """Sums over each block's pixels along the last axis (empty blocks: 0)."""
        out = np.zeros((*values.shape[:-1], len(self.starts)))
        full = self.counts > 0
        out[..., full] = np.add.reduceat(values, self.starts[full], axis=-1)
        return out

    def fit(self, hz: float) -> FlickerFit:
        x = modulation_regressors(self.timestamp_s, self.exposure_s, hz)  # (n, 2)
        w, total = self.w, self.total
        xbar = (x.T @ w).T / total[:, None]  # x̄_p, (P, 2)
        pairs = ((0, 0), (0, 1), (1, 1))
        xx = np.stack([x[:, i] * x[:, j] for i, j in pairs], axis=-1)  # (n, 3)
        xbar2 = np.stack([xbar[:, i] * xbar[:, j] for i, j in pairs], axis=-1)  # (P, 3)
        # A = Σ w x̃ x̃ᵀ and b = Σ w x̃ ỹ per block (Σ_i w ỹ = 0 for each pixel, so x̃ ỹ → x ỹ).
        sxx = self._by_block(xx.T @ w - total * xbar2.T)  # (3, K)
        b = self._by_block(x.T @ self.dy).T  # (K, 2)
        A = np.stack([np.stack([sxx[0], sxx[1]], -1), np.stack([sxx[1], sxx[2]], -1)], -2)  # (K, 2, 2)
        # A little ridge keeps a direction the window cannot see (the regressors barely vary
        # along it, e.g. flicker locked to the frame rate seen only by short exposures) at 0
        # instead of letting noise blow it up; the direction it can see is hardly touched.
        ridge = RIDGE * self.weight_k
        fitted = np.trace(A, axis1=1, axis2=2) > ridge
        A_ridge = np.where(fitted[:, None, None], A + ridge[:, None, None] * np.eye(2), np.eye(2))
        beta = np.linalg.solve(A_ridge, b[..., None])[..., 0]  # (K, 2)
        beta[~fitted] = 0.0
        # Each frame's score per block, s = Σ_p w x̃ ỹ − (Σ_p w x̃ x̃ᵀ) β.
        q1 = np.stack([self._by_block(self.dy * xbar[:, j]) for j in range(2)], -1)  # (n, K, 2)
        r1 = np.stack([self._by_block(w * xbar[:, j]) for j in range(2)], -1)  # (n, K, 2)
        r2 = np.stack([self._by_block(w * xbar2[:, j]) for j in range(3)], -1)  # (n, K, 3)
        r2 = np.stack([np.stack([r2[..., 0], r2[..., 1]], -1), np.stack([r2[..., 1], r2[..., 2]], -1)], -2)
        xi = x[:, None, :]  # (n, 1, 2)
        s_xy = xi * self.dy_k[..., None] - q1
        s_xx = (
            (xi[..., :, None] * xi[..., None, :]) * self.w_k[..., None, None]
            - xi[..., :, None] * r1[..., None, :]
            - r1[..., :, None] * xi[..., None, :]
            + r2
        )
        score = s_xy - np.einsum("nkij,kj->nki", s_xx, beta)  # (n, K, 2)
        n = len(self.timestamp_s)
        meat = np.einsum("nki,nkj->kij", score, score) * (n / max(n - 1, 1))
        # z² = βᵀ Cov⁻¹ β twice, and the smaller kept: with Cov = σ² A⁻¹ (pixels independent,
        # many degrees of freedom), z² = bᵀβ / σ²; clustered by frame, Cov = A⁻¹ M A⁻¹ and
        # z² = bᵀ M⁻¹ b (robust to a wobble shared by a whole frame, but with one degree of
        # freedom a frame its tail is heavy when few frames see a block).
        rss = self.syy - 2 * np.einsum("ki,ki->k", beta, b) + np.einsum("ki,kij,kj->k", beta, A, beta)
        sigma2 = np.maximum(rss, 0.0) / self.dof
        z2_pixels = np.einsum("ki,ki->k", b, beta) / np.maximum(sigma2, 1e-300)
        meat = np.where(fitted[:, None, None], meat, np.eye(2))
        floor = 1e-12 * np.maximum(np.trace(meat, axis1=1, axis2=2), 1e-300)
        meat = meat + floor[:, None, None] * np.eye(2)
        z2_frames = np.einsum("ki,ki->k", b, np.linalg.solve(meat, b[..., None])[..., 0])
        significance = np.where(fitted, np.sqrt(np.maximum(np.minimum(z2_pixels, z2_frames), 0.0)), 0.0)
        depth = np.where(fitted, np.hypot(beta[:, 0], beta[:, 1]), np.nan)
        phase = np.where(fitted, np.arctan2(beta[:, 1], beta[:, 0]), np.nan)
        flickering = fitted & (significance >= MIN_SIGNIFICANCE) & (depth >= MIN_DEPTH)
        grid = self.grid
        return FlickerFit(
            hz,
            depth.reshape(grid),
            phase.reshape(grid),
            significance.reshape(grid),
            flickering.reshape(grid),
        )
