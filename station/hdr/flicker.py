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
scene may flicker (one lamp among daylight), so the fit is local: per block of a coarse grid
(:data:`GRID`), a depth m, phase φ and significance z (:class:`~station.hdr.flicker_fit.FlickerFit`),
fitted by weighted least squares in :mod:`station.hdr.flicker_fit` (the model, the evidence it
uses and what it trusts are described there). 100 and 120 Hz are each fitted; the report's
frequency is the one whose flickering blocks carry the larger Σz².

A block mixing lamp and daylight reports the mixed depth, a lower bound for the lamp's own,
and so does flicker locked to the frame rate where few pixels see two exposures (the ridge
shrinks it); the report's :attr:`FlickerReport.depth` is the largest over the flickering
blocks.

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

from station.core.calibration import InverseResponse
from station.core.errors import StationError
from station.core.frames import Bracket, Frame
from station.hdr.flicker_fit import (
    BlockDesign,
    FlickerFit,
    Sample,
    block_ids,
    reduce_frame,
    sample_stride,
)

__all__ = [
    "FLICKER_HZ",
    "GRID",
    "WINDOW_S",
    "AveragingWindow",
    "FlickerDetector",
    "FlickerReport",
    "averaged_modulation",
    "averaging_window",
    "detect_flicker",
    "flicker_safe_exposures",
    "seen_depth",
]

FLICKER_HZ = (100.0, 120.0)
"""The flicker frequencies fitted: twice the 50 and 60 Hz mains."""
GRID = (16, 16)
"""Blocks (rows, columns) the image is cut into; a lamp shows in the blocks it covers."""
WINDOW_S = 3.0
"""The streaming detector's window: 90 frames at 30 fps, 18 brackets of 5."""
MIN_FRAMES = 6
"""Fewer frames in a window than this, and nothing is fitted."""


# --- the model ------------------------------------------------------------------------------


def seen_depth(exposure_s: float | np.ndarray, hz: float) -> np.ndarray:
    """|S(T)| = |sin(πfT) / (πfT)|: the share of a lamp's modulation depth that an exposure of
    ``exposure_s`` sees (1 for a very short one, 0 for a whole number of periods)."""
    x = np.pi * hz * np.asarray(exposure_s, dtype=np.float64)
    return np.abs(np.sinc(x / np.pi))


# --- the report ------------------------------------------------------------------------------


@dataclass(frozen=True)
class FlickerReport:
    """What a window of frames says about flicker: one
    :class:`~station.hdr.flicker_fit.FlickerFit` per frequency."""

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


def _report(
    samples: Sequence[Sample],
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
    design = BlockDesign(samples, shape, response, grid)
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
    stride = sample_stride(shape)
    return _report([reduce_frame(f, stride) for f in ordered], shape, response, frequencies_hz, grid)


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
        self._samples: list[Sample] = []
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
                self._samples.append(reduce_frame(frame, sample_stride(shape)))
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
