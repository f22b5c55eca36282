"""Whether a captured bracket is fit to light the scene, checked before the live loop uses it.

A bracket that fails is discarded with a warning and the last good lighting stays on the
wall. Three faults are caught:

- **stale**: a frame of the previous bracket (by sequence number and timestamp) came again:
  the camera handed over an old buffer. A sliding window (``window``, the newest frame of
  each exposure) shares frames with the previous one and is stale only when it brings no new
  frame. A looped recording or a reopened camera that numbers its frames afresh is not stale;
- **wrong exposure**: a frame's brightness does not follow its recorded exposure. On the
  pixels well exposed in the longer of two neighbouring frames, the ratio of their summed
  linearised values must be within ``EXPOSURE_RATIO_TOLERANCE`` (a factor) of the exposure ratio; a
  frame still carrying the old exposure after a change is off by the whole step. A pair
  whose sum misses passes when the median over blocks is within the tolerance (the scene
  changed in part between the frames: a lamp switched on within a sliding window);
- **unusable**: every frame saturated, or every frame black, over almost all the image.

Mains flicker (:mod:`station.hdr.flicker`) moves the brightness of short exposures of a
flickering lamp by up to its depth m, so a pair dominated by the lamp can miss the ratio by
(1 + m)/(1 − m), 1.86× at m = 0.3, with nothing wrong, and a frame at the wrong exposure can
pass by the same margin. Given a flicker report with flickering blocks (of frames of this
size), every pair is judged instead by the first of these that applies:

1. the same ratio on the pixels outside the flickering blocks (grown by
   ``FLICKER_MARGIN_BLOCKS`` for the lamp's halo), where at least ``MIN_PAIR_PIXELS`` remain;
2. else the ratio against the exposure ratio times the modulation the report predicts for
   the two frames' windows, block by block, weighted by each block's share of the pair's
   linearised sum, when both frames start within ``MAX_REPORT_AGE_S`` of the report's newest
   frame (the phase is extrapolated; mains frequency drifts);
3. else the plain ratio.

Either way a frame at the previous exposure stays caught: it is off by the 2–8× step
against what the flicker explains. Without a report (or with one that finds no flicker)
the check is the plain one.
"""

from __future__ import annotations

import itertools

import numpy as np

from station.core.calibration import InverseResponse, saturation_code
from station.core.frames import Bracket, Frame
from station.hdr.flicker import FlickerReport
from station.hdr.flicker_fit import block_ids

__all__ = ["EXPOSURE_RATIO_TOLERANCE", "bracket_problem"]

EXPOSURE_RATIO_TOLERANCE = 1.5
"""A frame pair's brightness ratio may differ from its exposure ratio by this factor
(0.6 stop): well above the noise of a median over thousands of pixels, well under the
2–8× steps of a bracket."""
UNUSABLE_FRACTION = 0.98
"""A bracket whose shortest frame is saturated, or whose longest is black, over this share
of its pixels holds no usable measurement."""
MIN_PAIR_PIXELS = 64
"""Fewer well-exposed pixels in a frame pair than this, and their ratio is not checked."""
MID_RANGE = (0.2, 0.9)
"""The codes, as fractions of the saturation code, that count as well exposed."""
GRID = (16, 16)
"""Blocks (rows, columns) over which a pair's ratio is also taken, block by block."""
MIN_BLOCK_PIXELS = 32
MIN_BLOCKS = 8
"""A pair whose summed ratio misses is still good when the median ratio over the blocks with
``MIN_BLOCK_PIXELS`` well-exposed pixels each (at least ``MIN_BLOCKS`` of them) is within the
tolerance: frames of a sliding window (:mod:`station.drivers.exposure_cycle`) are taken up to
four frames apart, and a lamp switched on between them moves the sum over its few blocks."""
FLICKER_MARGIN_BLOCKS = 1
"""The flickering blocks are grown by this many blocks before the ratio is measured outside them."""
MAX_REPORT_AGE_S = 1.0
"""How far past a flicker report's newest frame its phase is trusted to predict a frame's
brightness: 0.1 period of drift where the mains is 0.05 Hz off (the flicker 0.1 Hz)."""


def bracket_problem(
    bracket: Bracket,
    previous: Bracket | None,
    response: InverseResponse,
    flicker: FlickerReport | None = None,
    *,
    window: bool = False,
) -> str | None:
    """Why ``bracket`` must be discarded, as the end of a sentence, or None when it may be used.

    ``flicker``: the newest flicker report on the frames' camera (same clock and image size),
    which lets a pair's ratio miss by what the flicker explains; see the module's docs.
    ``window``: the bracket is a sliding window, which may share frames with the previous one."""
    if previous is not None:
        held = {(f.sequence, f.timestamp_s) for f in previous.frames}
        repeated = [(f.sequence, f.timestamp_s) in held for f in bracket.frames]
        if all(repeated) if window else any(repeated):
            return "it repeats frames of the previous bracket (stale)"
    saturated = saturation_code(response.bit_depth)
    shortest, longest = bracket.frames[0].pixels, bracket.frames[-1].pixels
    if np.mean(shortest.max(axis=-1) >= saturated) >= UNUSABLE_FRACTION:
        return "even its shortest exposure is saturated almost everywhere"
    black = _black_code(response)
    if np.mean(longest.max(axis=-1) <= black) >= UNUSABLE_FRACTION:
        return "even its longest exposure is black almost everywhere"
    shape = shortest.shape[:2]
    if flicker is not None and not (flicker.flickering and flicker.shape == shape):
        flicker = None
    grid = GRID if flicker is None else flicker.grid
    blocks = (block_ids(shape, grid).ravel(), grid[0] * grid[1])
    for a, b in itertools.pairwise(bracket.frames):
        sums = _pair_sums(a.pixels, b.pixels, response, saturated, blocks)
        if sums is None:
            continue
        xa, xb, counts = sums
        expected = (b.exposure_s * b.gain) / (a.exposure_s * a.gain)
        if flicker is not None:
            problem = _judge_with_flicker(a, b, xa, xb, counts, expected, flicker)
        else:
            problem = _judge(a, b, _ratio(xa.sum(), xb.sum()), expected)
            if problem is not None and _most_blocks_agree(xa, xb, counts, expected):
                problem = None
        if problem is not None:
            return problem
    return None


def _judge(a: Frame, b: Frame, ratio: float, expected: float, how: str = "") -> str | None:
    if _within(ratio / expected):
        return None
    return (
        f"frames at {a.exposure_s:.6g} s and {b.exposure_s:.6g} s differ {ratio:.3g}× in "
        f"brightness{how}, not {expected:.3g}× (a wrong or stale exposure)"
    )


def _within(factor: float) -> bool:
    return 1 / EXPOSURE_RATIO_TOLERANCE <= factor <= EXPOSURE_RATIO_TOLERANCE


def _ratio(xa: float, xb: float) -> float:
    return float(xb / xa) if xa > 0 else float("inf")


def _judge_with_flicker(
    a: Frame,
    b: Frame,
    xa: np.ndarray,
    xb: np.ndarray,
    counts: np.ndarray,
    expected: float,
    flicker: FlickerReport,
) -> str | None:
    """The pair judged allowing for ``flicker`` (rules 1–3 of the module's docs): None when it
    passes, else why not."""
    hz = flicker.frequency_hz
    outside = ~flicker.block_mask(FLICKER_MARGIN_BLOCKS).ravel()
    if counts[outside].sum() >= MIN_PAIR_PIXELS:
        ratio = _ratio(xa[outside].sum(), xb[outside].sum())
        return _judge(a, b, ratio, expected, f" outside the {hz:g} Hz flickering region")
    ratio = _ratio(xa.sum(), xb.sum())
    if max(a.timestamp_s, b.timestamp_s) > flicker.newest_s + MAX_REPORT_AGE_S:
        return _judge(a, b, ratio, expected)
    log_a = flicker.log_modulation(a.timestamp_s, a.exposure_s).ravel()
    log_b = flicker.log_modulation(b.timestamp_s, b.exposure_s).ravel()
    explained = expected * float(np.sum(xa * np.exp(log_b - log_a)) / max(xa.sum(), 1e-300))
    if _within(ratio / explained):
        return None
    return (
        f"frames at {a.exposure_s:.6g} s and {b.exposure_s:.6g} s differ {ratio:.3g}× in "
        f"brightness, not the {explained:.3g}× that {expected:.3g}× and the {hz:g} Hz flicker "
        "explain (a wrong or stale exposure)"
    )


def _most_blocks_agree(xa: np.ndarray, xb: np.ndarray, counts: np.ndarray, expected: float) -> bool:
    """Whether the median ratio over the blocks with pixels enough for one is within the
    tolerance, when there are :data:`MIN_BLOCKS` such blocks: a change in part of the scene
    between the frames' times moves a few blocks, a wrong exposure moves them all."""
    held = (counts >= MIN_BLOCK_PIXELS) & (xa > 0)
    if np.count_nonzero(held) < MIN_BLOCKS:
        return False
    return _within(float(np.median(xb[held] / xa[held])) / expected)


def _black_code(response: InverseResponse) -> int:
    """The highest code still at the black level (the inverse response's first step)."""
    green = response.table[:, 1]
    return int(np.searchsorted(green, green[0], side="right")) - 1 + 2


def _pair_sums(
    a: np.ndarray,
    b: np.ndarray,
    response: InverseResponse,
    saturated: int,
    blocks: tuple[np.ndarray, int] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Summed linearised green values of a and b (b the longer exposure) on the pixels that b
    holds in the middle of its range, per block of ``blocks`` (each pixel's block and the
    number of blocks; one block when None), with the
    pixel counts; None when fewer than ``MIN_PAIR_PIXELS`` pixels qualify. Choosing the
    pixels by b alone and summing keeps a's noise from biasing the ratio, which a median of
    per-pixel ratios near black does (it read 1.3 for a true 8 on the fake camera)."""
    ga, gb = a[..., 1].ravel(), b[..., 1].ravel()
    good = (gb >= MID_RANGE[0] * saturated) & (gb <= MID_RANGE[1] * saturated)
    if np.count_nonzero(good) < MIN_PAIR_PIXELS:
        return None
    ids, n = (np.zeros(np.count_nonzero(good), int), 1) if blocks is None else (blocks[0][good], blocks[1])
    xa = np.bincount(ids, response.table[ga[good], 1], minlength=n)
    xb = np.bincount(ids, response.table[gb[good], 1], minlength=n)
    return xa, xb, np.bincount(ids, minlength=n)
