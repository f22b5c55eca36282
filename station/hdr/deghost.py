"""Deghosting for the numpy merge (:func:`station.hdr.merge.merge_reference`): per pixel, the
reference estimate a bracket's frames are compared with, and which frames agree with it.

Split out of :mod:`station.hdr.merge`, which keeps the weighting, the per-code tables and the
merge itself; this module holds the consistency test between frames. It works on arrays only
(looked up from the merge's tables), so it imports nothing of the merge. ``kernels/merge.cl``
applies the same rule on the device.

The frames of a bracket are not taken at one instant (a person walks past the ball; the live
loop's sliding window holds frames up to ~133 ms apart, stale after a lighting change), and
averaging a moving edge leaves a double one. The reference frame r is the bracket's newest
(largest ``timestamp_s``, ties by ``sequence``; :func:`reference_order`).
Per pixel, with k = ``ghost_sigmas`` and ρ = ``ghost_relative``
(:class:`~station.hdr.merge.MergeSettings`):

1. Where r is censored in a channel, it still says something: saturated, the radiance is at
   least its lower bound B = x(z_sat)/(t_r g_r); dark (zero weight and its reading at most its
   upper bound B = x(z_floor)(1 + 3/MIN_SNR)/(t_r g_r)), at most B. An estimate L_f (variance
   σ_f²) contradicts it when it lies beyond B by more than k·sqrt(σ_f² + σ_B² + (ρB)²), σ_B²
   being r's variance at the bound's code. A pixel of r with one channel saturated and
   another dark says nothing (a defect, not an exposure: Memorial's scan pixels (0, 0, 255)).
2. The reference estimate L_q comes from the first frame q in
   :func:`reference_order` (r, then the others nearest to it in time) that
   is usable there (all three channels carry weight) and does not contradict r's bounds.
3. Every other usable frame f is kept only where, on every channel,
   |L_f − L_q| ≤ k·sqrt(σ_f² + σ_q² + (ρ·L_q)²), and it does not contradict r's bounds. The
   kept frames (q always among them) merge as in :mod:`station.hdr.merge`, with their variance.
4. Where usable frames exist but every one contradicts r's bounds, r alone is kept: its
   measured channels keep its estimate and its censored ones its own bound, flagged.

Where no frame is usable the pixel merges as before, all frames kept. A pixel where some
usable frame was left out is ``HdrImage.ghosted``. ρ covers the disagreement between frames
that no noise model holds: response fit and exposure-time error (Memorial's film: times off by
up to 25%; see ``MergeSettings.ghost_relative`` for the measurement that set it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from station.core.frames import Bracket

__all__ = ["Censored", "GhostReference", "LookUp", "ghost_reference", "reference_order"]

LookUp = Callable[..., list[np.ndarray]]
"""``look_up(i, *columns)``: frame i's merge-table columns (w·L, w, w²σ², L, σ²)[columns] at
its codes, (H, W, 3) each (:func:`station.hdr.merge.merge_tables`)."""


def reference_order(bracket: Bracket) -> tuple[int, ...]:
    """Indices into ``bracket.frames`` (shortest exposure first): the reference frame, the newest
    (largest ``timestamp_s``, ties by ``sequence``), then the others nearest to it in time
    first (ties: nearest in sequence, then the shorter exposure)."""
    frames = bracket.frames
    r = max(range(len(frames)), key=lambda i: (frames[i].timestamp_s, frames[i].sequence))
    t, n = frames[r].timestamp_s, frames[r].sequence
    return tuple(
        sorted(
            range(len(frames)),
            key=lambda i: (i != r, abs(frames[i].timestamp_s - t), abs(frames[i].sequence - n), i),
        )
    )


class Censored:
    """What the reference frame r says where it is censored: per channel, saturated (the radiance
    is at least its lower bound) or dark (at most its upper bound), and whether an estimate
    contradicts that by more than k combined σ (float64, step 1 of the module docstring).
    A pixel of r with one channel saturated and another dark says nothing: no exposure puts
    one colour's channels the whole code range apart, a defect does (Memorial's shortest frame
    holds (0, 0, 255) scan pixels in 4.4% of its area, which would have kept it alone there)."""

    def __init__(
        self, weight: np.ndarray, estimate: np.ndarray, codes: np.ndarray, bounds: np.ndarray, sat_code: int
    ) -> None:
        saturated = (weight <= 0) & (codes >= sat_code)
        dark = (weight <= 0) & ~saturated & (estimate <= bounds[1])
        plain = ~(saturated.any(axis=-1, keepdims=True) & dark.any(axis=-1, keepdims=True))
        self.saturated, self.dark = saturated & plain, dark & plain
        self.bounds = bounds

    def contradicted(self, estimate: np.ndarray, variance: np.ndarray, k2: float, rho2: float) -> np.ndarray:
        """(H, W) bool: some channel of ``estimate`` lies beyond one of r's bounds by more than kσ."""
        high, low, var_high, var_low = self.bounds
        below = high - estimate
        above = estimate - low
        too_low = self.saturated & (below > 0) & (below**2 > k2 * (variance + var_high + rho2 * high**2))
        too_high = self.dark & (above > 0) & (above**2 > k2 * (variance + var_low + rho2 * low**2))
        return np.any(too_low | too_high, axis=-1)


@dataclass(frozen=True)
class GhostReference:
    """Steps 1, 2 and 4 of the module docstring for one bracket, and step 3 per frame (:meth:`kept`)."""

    reference: int
    """r, the index of the reference frame in the bracket."""
    estimate: np.ndarray
    """L_q per pixel and channel, (H, W, 3); 0 where no frame gave one."""
    variance: np.ndarray
    """σ_q², (H, W, 3); 0 where no frame gave one."""
    found: np.ndarray
    """(H, W) bool: a reference estimate L_q exists."""
    alone: np.ndarray
    """(H, W) bool: usable frames exist but all contradict r's bounds, so r alone is kept."""
    clash: dict[int, np.ndarray]
    """Per frame, (H, W) bool: where it contradicts r's censored bounds."""
    k2: float
    """k², ``ghost_sigmas`` squared."""
    rho2: float
    """ρ², ``ghost_relative`` squared."""

    def kept(self, i: int, usable: np.ndarray, estimate: np.ndarray, variance: np.ndarray) -> np.ndarray:
        """(H, W) bool: where frame ``i`` is kept, given where it is ``usable`` (H, W) and its
        ``estimate`` and ``variance`` (H, W, 3)."""
        tolerance = self.k2 * (variance + self.variance + self.rho2 * self.estimate**2)
        agrees = np.all((estimate - self.estimate) ** 2 <= tolerance, axis=-1) & ~self.clash[i]
        return np.where(self.found, ~usable | agrees, ~self.alone | (i == self.reference))


def ghost_reference(
    look_up: LookUp,
    order: Sequence[int],
    codes: np.ndarray,
    bounds: np.ndarray,
    sat_code: int,
    ghost_sigmas: float,
    ghost_relative: float,
) -> GhostReference:
    """The reference estimate of a bracket whose frames, in ``order``
    (:func:`reference_order`: r first), are looked up by ``look_up``; ``codes``
    (H, W, 3) and ``bounds`` (4, 3; :func:`~station.hdr.merge.frame_bounds`) are r's."""
    k2, rho2 = ghost_sigmas**2, ghost_relative**2
    r = order[0]
    weight_r, estimate_r = look_up(r, 1, 3)
    shape = codes.shape
    censored = Censored(weight_r, estimate_r, codes, bounds, sat_code)
    reference, reference_var = np.zeros(shape), np.zeros(shape)
    found = np.zeros(shape[:2], bool)
    usable_any = np.zeros(shape[:2], bool)
    clash = {}
    for i in order:
        weight, estimate, variance = look_up(i, 1, 3, 4)
        usable = np.all(weight > 0, axis=-1)
        clash[i] = censored.contradicted(estimate, variance, k2, rho2)
        take = ~found & usable & ~clash[i]
        reference[take], reference_var[take] = estimate[take], variance[take]
        found |= take
        usable_any |= usable
    return GhostReference(r, reference, reference_var, found, usable_any & ~found, clash, k2, rho2)
