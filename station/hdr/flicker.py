"""Mains flicker in exposure brackets: detect it, choose exposures that cannot see it, and
say how many brackets an average needs to cancel it.

LED and fluorescent lamps flicker at twice the mains frequency, f = 100 or 120 Hz. A lamp of
relative brightness 1 + m·sin(ωt + φ) (ω = 2πf, t on the frames' monotonic clock, m the
depth) seen by an exposure of length T starting at t gives the mean

    b(t, T) / B = 1 + m · (cos(ωt + φ) − cos(ω(t + T) + φ)) / (ωT)
                = 1 + m · S(T) · sin(ω t_mid + φ),    S(T) = sin(ωT/2) / (ωT/2),  t_mid = t + T/2,

so an exposure of a whole number of periods sees none of it (S = 0) and a short one sees it
all (S → 1). Writing a = m cos φ and c = m sin φ, the modulation a·u + c·v with
u = S sin(ω t_mid), v = S cos(ω t_mid) is linear in (a, c).

**Detection** (:func:`detect_flicker`, streaming: :class:`FlickerDetector`). Only part of a
scene may flicker (one lamp among daylight), so the fit is local: the image is cut into a
coarse grid of blocks (:data:`GRID`), and in each block the green channel of every
(sub-sampled) pixel is linearised by the calibrated inverse response and divided by
exposure × gain: a radiance estimate per frame. A pixel counts at an exposure only when it
is well exposed (:data:`WELL_EXPOSED`) in *every* frame of that exposure in the window, so
flicker never moves a pixel in or out. Its log radiance is then fitted as

    log r(p, i) = log R_p + a_k u_i + c_k v_i + noise      (one R_p per pixel, one (a, c) per block k)

by weighted linear least squares (a fixed effect per pixel; weights ∝ the pixel's exposure,
i.e. inverse shot-noise variance). Both kinds of evidence enter: the same exposure at
different lamp phases over the window, and one pixel at two exposures that see different
shares S of the modulation (the only evidence when the flicker is locked to the frame rate,
120 Hz at 30 fps). The depth of a block is m = √(a² + c²), its phase φ = atan2(c, a), and its
significance z = √(βᵀ Cov⁻¹ β), the smaller of two: with Cov for independent pixels (σ² from
the residuals), and with Cov clustered by frame (a gain or exposure wobble shared by a
frame's pixels is not taken for independent evidence). A small ridge (:data:`RIDGE`) keeps a
direction of (a, c) that the window barely sees at 0. A block flickers when
z ≥ :data:`MIN_SIGNIFICANCE` and m ≥ :data:`MIN_DEPTH`. 100 and 120 Hz are each fitted; the
report's frequency is the one whose flickering blocks carry the larger Σz².

A block mixing lamp and daylight reports the mixed depth, a lower bound for the lamp's own,
and so does flicker locked to the frame rate where few pixels see two exposures (the ridge
shrinks it); the report's :attr:`FlickerReport.depth` is the largest over the flickering
blocks.

The fit trusts the recorded exposure times, the timestamps (exposure start; 1 ms of jitter is
36° of phase at 100 Hz) and the calibration: a constant error in one exposure's time looks,
to the cross-exposure part, like modulation locked to the frame rate.

**Exposures** (:func:`flicker_safe_exposures`): an exposure of one period 1/f or longer is
rounded to a whole number of periods, within the camera's limits and step; a shorter one
cannot be and is kept (it sees the modulation at up to its full depth, :func:`seen_depth`).

**Averaging** (:func:`averaging_window`, :func:`averaged_modulation`): with n exposures cycled
one per frame at ``fps``, one exposure's frames are n/fps apart, so its lamp phase advances
δ = frac(f·n/fps) periods per bracket. The mean of K consecutive brackets keeps
|sin(πKδ) / (K sin(πδ))| of the modulation: 0 once Kδ is whole (100 Hz at 30 fps: δ = 1/3,
K = 3), and 1 for every K when δ = 0 (120 Hz at 30 fps: every frame sees the same phase;
only whole-period exposures help).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from station.core.calibration import InverseResponse, saturation_code
from station.core.errors import StationError
from station.core.frames import Bracket, Frame

__all__ = [
    "FLICKER_HZ",
    "GRID",
    "MIN_DEPTH",
    "MIN_SIGNIFICANCE",
    "WELL_EXPOSED",
    "WINDOW_S",
    "AveragingWindow",
    "FlickerDetector",
    "FlickerFit",
    "FlickerReport",
    "averaged_modulation",
    "averaging_window",
    "block_ids",
    "detect_flicker",
    "flicker_safe_exposures",
    "modulation_regressors",
    "seen_depth",
]

FLICKER_HZ = (100.0, 120.0)
"""The flicker frequencies fitted: twice the 50 and 60 Hz mains."""
GRID = (16, 16)
"""Blocks (rows, columns) the image is cut into; a lamp shows in the blocks it covers."""
MIN_SIGNIFICANCE = 6.0
"""A block flickers only when its depth is this many standard errors: with 2 × 256 block fits
a window, pure noise (a χ²₂ tail, e^(−z²/2) = 1.5e-8 a fit) passes it about once in 10⁵
windows; over 100 still windows of the tests the largest z was 4.4."""
MIN_DEPTH = 0.02
"""And only when its depth is at least this: 2% modulation changes no lighting noticeably."""
WINDOW_S = 3.0
"""The streaming detector's window: 90 frames at 30 fps, 18 brackets of 5."""
WELL_EXPOSED = (0.2, 0.9)
"""Codes, as fractions of the saturation code, at which a pixel's reading is used."""
MAX_SAMPLES = 40_000
"""The image is sub-sampled by a whole stride to at most about this many pixels."""
MIN_FRAMES = 6
"""Fewer frames in a window than this, and nothing is fitted."""
RIDGE = 1e-4
"""Ridge on the fit, as a variance of the regressors (u, v) per unit weight: a block whose
pixels see them vary by much less than 1% rms in some direction reports no modulation along it
(without it, numerically singular blocks reported depths of 1e11)."""


# --- the model ------------------------------------------------------------------------------


def seen_depth(exposure_s: float | np.ndarray, hz: float) -> np.ndarray:
    """|S(T)| = |sin(πfT) / (πfT)|: the share of a lamp's modulation depth that an exposure of
    ``exposure_s`` sees (1 for a very short one, 0 for a whole number of periods)."""
    x = np.pi * hz * np.asarray(exposure_s, dtype=np.float64)
    return np.abs(np.sinc(x / np.pi))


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


# --- the report ------------------------------------------------------------------------------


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


@dataclass(frozen=True)
class FlickerReport:
    """What a window of frames says about flicker: one :class:`FlickerFit` per frequency."""

    shape: tuple[int, int]
    """The frames' image size (H, W)."""
    grid: tuple[int, int]
    fits: tuple[FlickerFit, ...]
    frames: int
    """Frames in the window."""
    span_s: float
    """From the first frame's start to the last frame's."""
    newest_s: float
    """The last frame's start: the phase is measured up to here (NaN for no frames)."""

    @property
    def best(self) -> FlickerFit | None:
        """The fit with the most evidence among those with a flickering block, or None."""
        candidates = [fit for fit in self.fits if fit.flickering.any()]
        return max(candidates, key=lambda fit: fit.evidence) if candidates else None

    @property
    def flickering(self) -> bool:
        return self.best is not None

    @property
    def frequency_hz(self) -> float | None:
        best = self.best
        return None if best is None else best.frequency_hz

    @property
    def mask(self) -> np.ndarray:
        """The flickering blocks (grid shape) at the report's frequency; none when it has none."""
        best = self.best
        return np.zeros(self.grid, bool) if best is None else best.flickering.copy()

    def _strongest(self) -> tuple[int, int] | None:
        best = self.best
        if best is None:
            return None
        depth = np.where(best.flickering, best.depth, -1.0)
        index = np.unravel_index(int(np.argmax(depth)), self.grid)
        return int(index[0]), int(index[1])

    @property
    def depth(self) -> float:
        """The largest depth over the flickering blocks (0 when none flicker)."""
        at = self._strongest()
        return 0.0 if at is None or self.best is None else float(self.best.depth[at])

    @property
    def phase_rad(self) -> float | None:
        """The phase of the deepest flickering block."""
        at = self._strongest()
        return None if at is None or self.best is None else float(self.best.phase_rad[at])

    @property
    def significance(self) -> float:
        """The largest significance at the report's frequency over its flickering blocks."""
        best = self.best
        return 0.0 if best is None else float(np.max(np.where(best.flickering, best.significance, 0.0)))

    def block_mask(self, margin_blocks: int = 0) -> np.ndarray:
        """:attr:`mask` grown by ``margin_blocks`` blocks each way (a lamp's halo reaches into
        blocks where it is not significant)."""
        mask = self.mask
        for _ in range(margin_blocks):
            grown = mask.copy()
            grown[1:, :] |= mask[:-1, :]
            grown[:-1, :] |= mask[1:, :]
            grown[:, 1:] |= mask[:, :-1]
            grown[:, :-1] |= mask[:, 1:]
            mask = grown
        return mask

    def pixel_mask(self, margin_blocks: int = 0) -> np.ndarray:
        """:meth:`block_mask` as an (H, W) mask of the frames' pixels."""
        return self.block_mask(margin_blocks).ravel()[block_ids(self.shape, self.grid)]

    def log_modulation(self, timestamp_s: float, exposure_s: float) -> np.ndarray:
        """log of the predicted brightness factor of each block (grid shape) for a frame exposed
        from ``timestamp_s`` for ``exposure_s``; all 0 when nothing flickers."""
        best = self.best
        if best is None:
            return np.zeros(self.grid)
        return best.log_modulation(timestamp_s, exposure_s)


# --- detection ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Sample:
    """A frame reduced to what the fit needs: sub-sampled green codes and its settings."""

    codes: np.ndarray
    exposure_s: float
    gain: float
    timestamp_s: float
    key: tuple[int, float]


def _stride(shape: tuple[int, int]) -> int:
    return max(1, math.ceil(math.sqrt(shape[0] * shape[1] / MAX_SAMPLES)))


def _reduce(frame: Frame, stride: int) -> _Sample:
    if frame.pixels.ndim != 3 or frame.pixels.shape[2] != 3:
        raise StationError(f"frame {frame.sequence} has shape {frame.pixels.shape}, not (H, W, 3)")
    codes = np.ascontiguousarray(frame.pixels[::stride, ::stride, 1]).ravel()
    return _Sample(
        codes, frame.exposure_s, frame.gain, frame.timestamp_s, (frame.sequence, frame.timestamp_s)
    )


class _Design:
    """The data of one window, sorted by block, shared by the fits at each frequency.

    Sums over a block's pixels are taken per frame as well as in all, so the covariance
    clustered by frame needs no (frames × pixels) residual array: with x̃ = x_i − x̄_p and
    ỹ = y − ȳ_p, a frame's score Σ_p w x̃ (ỹ − x̃ᵀβ) expands into x_i, x̄_p and the sums
    Σ_p w, Σ_p w ỹ, Σ_p w x̄_p, Σ_p w ỹ x̄_p, Σ_p w x̄_p x̄_pᵀ.
    """

    def __init__(
        self,
        samples: Sequence[_Sample],
        shape: tuple[int, int],
        response: InverseResponse,
        grid: tuple[int, int],
    ) -> None:
        stride = _stride(shape)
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


def _report(
    samples: Sequence[_Sample],
    shape: tuple[int, int],
    response: InverseResponse,
    frequencies_hz: Sequence[float],
    grid: tuple[int, int],
) -> FlickerReport:
    span = float(samples[-1].timestamp_s - samples[0].timestamp_s) if samples else 0.0
    newest = float(samples[-1].timestamp_s) if samples else math.nan
    if len(samples) < MIN_FRAMES:
        empty = np.full(grid, np.nan)
        fits = tuple(
            FlickerFit(hz, empty, empty, np.zeros(grid), np.zeros(grid, bool)) for hz in frequencies_hz
        )
        return FlickerReport(shape, grid, fits, len(samples), span, newest)
    design = _Design(samples, shape, response, grid)
    fits = tuple(design.fit(hz) for hz in frequencies_hz)
    return FlickerReport(shape, grid, fits, len(samples), span, newest)


def _check_options(frequencies_hz: Sequence[float], grid: tuple[int, int]) -> None:
    if not frequencies_hz or not all(math.isfinite(f) and f > 0 for f in frequencies_hz):
        raise StationError(f"flicker frequencies {tuple(frequencies_hz)} Hz must be positive")
    if len(grid) != 2 or not all(isinstance(g, int) and g >= 1 for g in grid):
        raise StationError(f"the flicker grid {grid} needs whole rows and columns of at least 1")


def _frames_of(frames: Frame | Bracket | Iterable[Frame]) -> list[Frame]:
    if isinstance(frames, Frame):
        return [frames]
    if isinstance(frames, Bracket):
        return list(frames.frames)
    return list(frames)


def detect_flicker(
    frames: Iterable[Frame],
    response: InverseResponse,
    *,
    frequencies_hz: Sequence[float] = FLICKER_HZ,
    grid: tuple[int, int] = GRID,
) -> FlickerReport:
    """Fit flicker at each of ``frequencies_hz`` to ``frames`` (any order; a frame seen twice, by
    sequence and timestamp, counts once), all of one size, exposed from ``timestamp_s``."""
    _check_options(frequencies_hz, grid)
    unique = {(f.sequence, f.timestamp_s): f for f in _frames_of(frames)}
    ordered = sorted(unique.values(), key=lambda f: (f.timestamp_s, f.sequence))
    if not ordered:
        raise StationError("flicker detection needs at least one frame")
    shape = ordered[0].pixels.shape[:2]
    if any(f.pixels.shape[:2] != shape for f in ordered):
        raise StationError("flicker detection needs frames of one size")
    stride = _stride(shape)
    return _report([_reduce(f, stride) for f in ordered], shape, response, frequencies_hz, grid)


class FlickerDetector:
    """:func:`detect_flicker` over a sliding window of the last ``window_s`` seconds: feed it
    every frame (or every bracket: frames it holds already, by sequence and timestamp, are
    skipped) and ask for :meth:`report` when a bracket is checked.

    It may be fed from one thread (the camera's) and asked from another: adding a frame costs
    a sub-sampled copy of its green channel; a report (about 0.1–0.3 s for 90 frames of
    128² on a busy 2-core machine, grows with pixels × frames) is computed outside the lock
    and cached until frames are added, so ask for it about once a second, not every frame."""

    def __init__(
        self,
        response: InverseResponse,
        *,
        window_s: float = WINDOW_S,
        frequencies_hz: Sequence[float] = FLICKER_HZ,
        grid: tuple[int, int] = GRID,
    ) -> None:
        _check_options(frequencies_hz, grid)
        if not (math.isfinite(window_s) and window_s > 0):
            raise StationError(f"the flicker window {window_s} s must be positive")
        self.response = response
        self.window_s = window_s
        self.frequencies_hz = tuple(frequencies_hz)
        self.grid = grid
        self._lock = threading.Lock()
        self._samples: list[_Sample] = []
        self._shape: tuple[int, int] | None = None
        self._version = 0
        self._cached: tuple[int, FlickerReport] | None = None

    def add(self, frames: Frame | Bracket | Iterable[Frame]) -> None:
        """Add new frames; a change of image size starts the window afresh."""
        new = sorted(_frames_of(frames), key=lambda f: (f.timestamp_s, f.sequence))
        with self._lock:
            for frame in new:
                shape = frame.pixels.shape[:2]
                if shape != self._shape:
                    self._samples, self._shape = [], shape
                key = (frame.sequence, frame.timestamp_s)
                if any(sample.key == key for sample in self._samples):
                    continue
                self._samples.append(_reduce(frame, _stride(shape)))
                self._version += 1
            if self._samples:
                newest = max(sample.timestamp_s for sample in self._samples)
                kept = [s for s in self._samples if s.timestamp_s >= newest - self.window_s]
                if len(kept) != len(self._samples):
                    self._version += 1
                self._samples = sorted(kept, key=lambda s: s.timestamp_s)

    def report(self) -> FlickerReport:
        """The fit over the window (cached until frames are added)."""
        with self._lock:
            if self._cached is not None and self._cached[0] == self._version:
                return self._cached[1]
            version, samples, shape = self._version, list(self._samples), self._shape or (1, 1)
        report = _report(samples, shape, self.response, self.frequencies_hz, self.grid)
        with self._lock:
            if self._version == version:
                self._cached = (version, report)
        return report


# --- exposures and averaging ---------------------------------------------------------------


def flicker_safe_exposures(
    exposures_s: Sequence[float], hz: float, min_s: float, max_s: float, step_s: float
) -> tuple[float, ...]:
    """``exposures_s`` with each one of a period 1/hz or longer rounded to the nearest whole
    number of periods the camera can take (a multiple of ``step_s`` within [min_s, max_s]),
    so that it integrates whole periods; shorter ones are kept. Where two would round to one
    time, the later takes the next whole number of periods free (up or down); where none is,
    it is kept as it was. The order is kept."""
    if not (math.isfinite(hz) and hz > 0):
        raise StationError(f"flicker frequency {hz} Hz must be positive")
    if not (0 < min_s <= max_s and math.isfinite(max_s) and step_s > 0 and math.isfinite(step_s)):
        raise StationError(
            f"the camera's exposure limits {min_s:g}–{max_s:g} s in steps of {step_s:g} s cannot be"
        )
    period = 1.0 / hz
    least = max(1, math.ceil(min_s * hz - 1e-9))  # whole periods the camera can take
    most = math.floor(max_s * hz + 1e-9)
    chosen: list[float] = []
    for exposure in exposures_s:
        if not (math.isfinite(exposure) and exposure > 0):
            raise StationError(f"exposure time {exposure!r} s must be positive and finite")
        if exposure < period or most < least:
            chosen.append(exposure)
            continue
        nearest = min(max(round(exposure * hz), least), most)
        nearby = range(max(nearest - 2, least), min(nearest + 2, most) + 1)
        for periods in sorted(nearby, key=lambda k: (abs(k - nearest), k)):
            applied = min(max(round(periods * period / step_s) * step_s, min_s), max_s)
            if not any(math.isclose(applied, other, rel_tol=1e-9) for other in chosen):
                chosen.append(applied)
                break
        else:
            chosen.append(exposure)
    return tuple(chosen)


def averaged_modulation(fps: float, hz: float, n_exposures: int, brackets: int) -> float:
    """The share of one frame's modulation left in the mean of one exposure's frames over
    ``brackets`` consecutive brackets of ``n_exposures`` cycled one per frame at ``fps``:
    |sin(πKδ) / (K sin(πδ))|, δ = frac(hz·n/fps) periods per bracket (1 when δ is 0).
    Multiply by the lamp's depth and :func:`seen_depth` of the exposure for the modulation itself."""
    if not (fps > 0 and hz > 0 and n_exposures >= 1 and brackets >= 1):
        raise StationError(
            f"fps={fps}, hz={hz}, n_exposures={n_exposures}, brackets={brackets} must all be positive"
        )
    turns = hz * n_exposures / fps
    delta = turns - round(turns)  # in (−½, ½]: the same aliasing, symmetric
    if abs(delta) < 1e-12:
        return 1.0
    value = math.sin(math.pi * brackets * delta) / (brackets * math.sin(math.pi * delta))
    return abs(value) if abs(value) > 1e-12 else 0.0


@dataclass(frozen=True)
class AveragingWindow:
    """How many consecutive brackets to average, and what they leave."""

    brackets: int
    residual: float
    """The share of one frame's modulation the mean keeps (:func:`averaged_modulation`)."""
    cancels: bool
    """Whether the residual is within the tolerance asked for; False when averaging cannot
    help (the flicker is locked to the bracket rate): choose whole-period exposures instead."""


def averaging_window(
    fps: float, hz: float, n_exposures: int, *, tolerance: float = 0.05, max_brackets: int = 8
) -> AveragingWindow:
    """The fewest consecutive brackets (at most ``max_brackets``) whose mean keeps at most
    ``tolerance`` of the modulation; where none does, the one that keeps least (1 when no
    window helps). 100 Hz at 30 fps: 3 brackets, residual 0; 120 Hz at 30 fps: 1, residual 1."""
    if max_brackets < 1 or not 0 <= tolerance < 1:
        raise StationError(f"max_brackets={max_brackets} must be ≥ 1 and tolerance={tolerance} in [0, 1)")
    best = AveragingWindow(1, averaged_modulation(fps, hz, n_exposures, 1), False)
    for k in range(1, max_brackets + 1):
        residual = averaged_modulation(fps, hz, n_exposures, k)
        if residual <= tolerance:
            return AveragingWindow(k, residual, True)
        if residual < best.residual - 1e-12:
            best = AveragingWindow(k, residual, False)
    return best
