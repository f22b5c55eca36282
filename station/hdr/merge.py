"""Merge an exposure bracket into linear HDR radiance with per-pixel variance.

Each frame's code z gives an estimate L = x(z) / (t·g) of the radiance, where x is the
calibrated inverse response (exposure per code), t the exposure time and g the gain.
Estimates are combined per channel with weights from ``WEIGHTINGS``:

- ``noise``: inverse variance w = (t·g)² / σ²(x), with σ²(x) from the calibration's noise:
  a shot-plus-read model plus quantisation (Granados et al. 2010, "Optimal HDR
  reconstruction with linear digital cameras"), or a per-code measurement. The output
  variance is 1/Σw.
- ``hat``: Debevec & Malik's (1997) triangle over the code range; the output variance
  is Σ w² σ² / (Σ w)².

``auto`` (the default) is ``noise`` where the calibration holds a noise model (measured by
photon transfer on a live camera, or per code from the bracket's own frames by
:mod:`station.hdr.noise`) and ``hat`` where it holds none. The noise floor then uses the
assumed :class:`~station.core.calibration.NoiseModel`.

Censored, carrying no weight: codes at or above ``SATURATION_FRACTION`` of full scale, and
codes whose signal-to-noise ratio is below :data:`MIN_SNR`. Near the noise floor a code is
dominated by read noise and rounding, and a ratio of such codes is neither unbiased nor
bounded: on the demo fixture's camera they put dark pixels at up to 14 000× the truth. A
frame counts for a pixel only where all three of its channels are usable, when some frame
is: mixing frames per channel tinted Memorial, whose exposure times are off by up to 25%.
A channel saturated in every frame gets the lower bound x(z_sat)/(t_min g), flagged. One
below the floor in every frame is flagged dark and keeps the longest frame's own reading,
at most the upper bound x(z_floor)(1 + 3/MIN_SNR)/(t_max g), z_floor being its first
usable code: noisy but unbiased (the fixture's dark ground comes out at its true median,
where the bound itself was 10–50× too bright and tinted it violet), and bounded (no
speckle). Either way the variance is the bound squared, so nothing leaves as a silent 0,
inf or NaN.

Deghosting (``MergeSettings.deghost``, on by default) leaves out, per pixel, the frames that
disagree with the bracket's newest (:func:`~station.hdr.deghost.reference_order`) by more than
``ghost_sigmas`` combined σ, and flags the pixel ``HdrImage.ghosted``: averaging a moving edge
leaves a double one. The rule, steps 1–4, is :mod:`station.hdr.deghost`'s docstring.

Every estimate is tabulated per code for each (exposure, gain), so the per-frame work is
a table lookup and a sum: an OpenCL kernel (``kernels/merge.cl``) by default, or the
float64 numpy reference :func:`merge_reference`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from station.core.calibration import InverseResponse, Noise, NoiseModel, saturation_code
from station.core.errors import StationError
from station.core.frames import Bracket, Frame
from station.core.products import HdrImage
from station.core.registry import BACKENDS, Method, Registry, check_choice
from station.hdr.deghost import GhostReference, LookUp, ghost_reference, reference_order
from station.kernels.merge import MergeKernel
from station.kernels.runtime import runtime

__all__ = [
    "AUTO",
    "MIN_SNR",
    "WEIGHTINGS",
    "MergeSettings",
    "MergeStage",
    "frame_bounds",
    "merge_bounds",
    "merge_reference",
    "merge_tables",
    "usable_codes",
]

Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""One exposure's (w·L, w, w²·σ², L, σ²) per code and channel (:func:`merge_tables`)."""

MIN_SNR = 5.0
"""Codes whose exposure is under this many noise σ carry no weight (see the module docstring)."""


def _noise_weights(codes: np.ndarray, variance: np.ndarray, max_code: int) -> np.ndarray:
    return 1.0 / variance


def _hat_weights(codes: np.ndarray, variance: np.ndarray, max_code: int) -> np.ndarray:
    z = codes / max_code
    return np.repeat(np.minimum(z, 1.0 - z)[:, None], 3, axis=1) + 1e-6


WEIGHTINGS: Registry[Callable[[np.ndarray, np.ndarray, int], np.ndarray]] = Registry(
    "merge weighting",
    Method(
        "noise",
        _noise_weights,
        "inverse variance: M. Granados et al. (2010), Optimal HDR reconstruction with linear digital cameras",
    ),
    Method(
        "hat",
        _hat_weights,
        "P. Debevec and J. Malik (1997), Recovering High Dynamic Range Radiance Maps from Photographs",
    ),
)


AUTO = "auto"
"""``noise`` weights where the camera's noise was measured, ``hat`` where it was not."""


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class MergeSettings:
    """``[merge]``: how a bracket becomes radiance."""

    weighting: str = AUTO
    """How a bracket's codes are weighted: "auto" (noise where the calibration measured the
    camera's noise, else hat) or one of :data:`WEIGHTINGS`."""
    backend: str = "opencl"
    """One of :data:`~station.core.registry.BACKENDS`."""
    deghost: bool = True
    """Leave out, per pixel, the frames that disagree with the bracket's newest one (a moving
    edge, or light that changed during the bracket); see :mod:`station.hdr.deghost`."""
    ghost_sigmas: float = 4.0
    """k: a frame disagrees when its estimate is more than k combined σ from the reference's
    (4σ: a still, noisy fake flags well under 0.1% of its pixels)."""
    ghost_relative: float = 0.15
    """ρ: the relative error between two frames' estimates that no noise model holds (response
    fit, exposure times), added to their variance as (ρ·L_ref)². Memorial (film, times off by
    up to 25%) drifts ~9% per stop between frames, and its near-floor codes (the reference
    estimate where its newest, shortest frame is dark) read up to 2× high: ρ = 0.1 moved the
    B/G of its frame 8 by 15%, 0.15 by 6% (3.4% of pixels flagged). k·ρ stays under 1, so an
    older frame ≤ 0.4× (a dark edge, a light switched on) or ≥ 1.6× the reference is caught."""

    def __post_init__(self) -> None:
        if self.weighting != AUTO:
            WEIGHTINGS.check(self.weighting)
        check_choice("merge backend", self.backend, BACKENDS)
        if not isinstance(self.deghost, bool):
            raise StationError(f"merge deghost = {self.deghost!r} must be true or false")
        if not (_is_number(self.ghost_sigmas) and math.isfinite(self.ghost_sigmas)):
            raise StationError(f"merge ghost_sigmas = {self.ghost_sigmas!r} must be a number of σ")
        if not 1.0 <= self.ghost_sigmas <= 100.0:
            raise StationError(
                f"merge ghost_sigmas = {self.ghost_sigmas} must be from 1 to 100 σ "
                "(under 1, still frames disagree with themselves)"
            )
        rho = self.ghost_relative
        if not (_is_number(rho) and math.isfinite(rho) and 0.0 <= rho <= 1.0):
            raise StationError(f"merge ghost_relative = {rho!r} must be a relative error from 0 to 1")

    def weighting_for(self, noise: Noise | None) -> str:
        """The weighting this setting means for a calibration whose noise is ``noise`` (None: unmeasured)."""
        if self.weighting != AUTO:
            return self.weighting
        return "hat" if noise is None else "noise"


def usable_codes(response: InverseResponse, noise: Noise) -> np.ndarray:
    """(2**bits, 3) bool: the codes that carry weight, above the noise floor and below saturation."""
    x = response.table
    usable = x >= MIN_SNR * np.sqrt(noise.exposure_variance(response))
    usable[0] = False
    usable[saturation_code(response.bit_depth) :] = False
    return usable


def merge_tables(
    response: InverseResponse, noise: Noise, weighting: str, exposure_s: float, gain: float
) -> Tables:
    """(w·L, w, w²·σ², L, σ²) for every code and channel of one exposure, float64 (2**bits, 3);
    L, unweighted, is what a dark pixel keeps from the longest frame; σ² (0 where w is) is
    what the deghosting compares frames with."""
    max_code = (1 << response.bit_depth) - 1
    codes = np.arange(max_code + 1, dtype=np.float64)
    scale = exposure_s * gain
    estimate = response.table / scale
    variance = noise.exposure_variance(response) / scale**2
    weights = np.where(
        usable_codes(response, noise), WEIGHTINGS.call(weighting, codes, variance, max_code), 0.0
    )
    measured = np.where(weights > 0, np.where(np.isfinite(variance), variance, 0.0), 0.0)
    return weights * estimate, weights, weights**2 * measured, estimate, measured


def frame_bounds(response: InverseResponse, noise: Noise, exposure_s: float, gain: float) -> np.ndarray:
    """(4, 3) float64 for one exposure, per channel: the saturated lower bound x(z_sat)/(t·g), the
    dark upper bound (the first usable code's exposure plus 3σ: noise can put a pixel just above
    the floor under it), and the variances of the last and the first usable code, which the
    deghosting takes for the bounds' own."""
    table = response.table
    scale = exposure_s * gain
    usable = usable_codes(response, noise)
    if not usable.any(axis=0).all():
        raise StationError("no code of this calibration is above its noise floor; check its noise model")
    channel = np.arange(3)
    first = usable.argmax(axis=0)
    last = len(table) - 1 - usable[::-1].argmax(axis=0)
    variance = noise.exposure_variance(response)
    high = table[saturation_code(response.bit_depth)] / scale
    low = table[first, channel] * (1.0 + 3.0 / MIN_SNR) / scale  # + 3σ at the floor
    return np.stack([high, low, variance[last, channel] / scale**2, variance[first, channel] / scale**2])


def merge_bounds(response: InverseResponse, noise: Noise, bracket: Bracket) -> np.ndarray:
    """Per channel: the saturated lower bound of the shortest frame, then the dark upper bound of
    the longest (:func:`frame_bounds`), (6,)."""
    shortest, longest = bracket.frames[0], bracket.frames[-1]
    high = frame_bounds(response, noise, shortest.exposure_s, shortest.gain)[0]
    low = frame_bounds(response, noise, longest.exposure_s, longest.gain)[1]
    return np.concatenate([high, low])


def _look_up(tables: Sequence[Tables], frames: Sequence[Frame], i: int, *columns: int) -> list[np.ndarray]:
    """Frame i's (w·L, w, w²σ², L, σ²)[columns] at its codes, (H, W, 3) each."""
    channel = np.arange(3)
    return [tables[i][column][frames[i].pixels, channel] for column in columns]


def _sums(
    look_up: LookUp, count: int, shape: tuple[int, ...], ghost: GhostReference | None
) -> tuple[np.ndarray, np.ndarray]:
    """(per channel, joint) × (num, den, spread) × (H, W, 3) over the kept frames, and (H, W)
    where a usable frame was left out (all False without ``ghost``)."""
    ghosted = np.zeros(shape[:2], bool)
    sums = np.zeros((2, 3, *shape))
    for i in range(count):
        value, weight, spread, *deghosting = look_up(i, 0, 1, 2, *((3, 4) if ghost is not None else ()))
        usable = np.all(weight > 0, axis=-1)
        kept = np.ones(shape[:2], bool)
        if ghost is not None:
            estimate, variance = deghosting
            kept = ghost.kept(i, usable, estimate, variance)
            ghosted |= usable & ~kept
        joint = (usable & kept)[..., None]
        sums[0] += (value, weight, spread) * kept[..., None]
        sums[1] += (value * joint, weight * joint, spread * joint)
    return sums, ghosted


def _radiance(
    sums: np.ndarray,
    look_up: LookUp,
    frames: Sequence[Frame],
    bounds: Sequence[np.ndarray],
    alone: np.ndarray,
    r: int,
    sat_code: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(radiance, variance, saturated, dark), (H, W, 3) each, from the :func:`_sums`: the joint
    ones where every channel has some, and the bounds where a channel has none (r's own where
    r is kept ``alone``)."""
    together = np.all(sums[1, 1] > 0, axis=-1, keepdims=True)
    num, den, spread = np.where(together, sums[1], sums[0])
    unmeasured = den <= 0
    safe = np.where(unmeasured, 1.0, den)
    radiance = np.where(unmeasured, 0.0, num / safe)
    variance = np.where(unmeasured, 0.0, spread / safe**2)
    # The bounds: the shortest kept frame's saturated one, the longest kept frame's dark one.
    lone = alone[..., None]
    short_codes = np.where(lone, frames[r].pixels, frames[0].pixels)
    high = np.where(lone, bounds[r][0], bounds[0][0])
    low = np.where(lone, bounds[r][1], bounds[-1][1])
    reading = look_up(len(frames) - 1, 3)[0]
    if alone.any():
        reading = np.where(lone, look_up(r, 3)[0], reading)
    saturated = unmeasured & (short_codes >= sat_code)
    dark = unmeasured & ~saturated
    kept_reading = np.minimum(reading, low)  # the longest kept frame's own reading, at most the bound
    radiance = np.where(saturated, high, np.where(dark, kept_reading, radiance))
    variance = np.where(saturated, high**2, np.where(dark, low**2, variance))
    return radiance, variance, saturated, dark


def merge_reference(
    bracket: Bracket,
    response: InverseResponse,
    noise: Noise | None = None,
    weighting: str = AUTO,
    *,
    settings: MergeSettings | None = None,
) -> HdrImage:
    """The float64 numpy merge, the reference the kernel is tested against (``auto`` weighting
    resolved as :class:`MergeSettings` does, before the assumed model stands in for no noise).
    ``settings`` gives the deghosting (its ``deghost``, ``ghost_sigmas``, ``ghost_relative``;
    default: :class:`MergeSettings`'s); the weighting is ``weighting``."""
    settings = settings or MergeSettings()
    weighting = MergeSettings(weighting).weighting_for(noise)
    noise = noise or NoiseModel()
    frames = bracket.frames
    sat_code = saturation_code(response.bit_depth)
    tables = [merge_tables(response, noise, weighting, f.exposure_s, f.gain) for f in frames]
    bounds = [frame_bounds(response, noise, f.exposure_s, f.gain) for f in frames]
    look_up = partial(_look_up, tables, frames)
    order = reference_order(bracket)
    r, shape = order[0], frames[0].pixels.shape
    ghost = None
    if settings.deghost and len(frames) > 1:
        k, rho = settings.ghost_sigmas, settings.ghost_relative
        ghost = ghost_reference(look_up, order, frames[r].pixels, bounds[r], sat_code, k, rho)
    sums, ghosted = _sums(look_up, len(frames), shape, ghost)
    alone = np.zeros(shape[:2], bool) if ghost is None else ghost.alone
    radiance, variance, saturated, dark = _radiance(sums, look_up, frames, bounds, alone, r, sat_code)
    ghosts = ghosted if settings.deghost else None
    return HdrImage(radiance, saturated, dark, bracket.sequence, variance, ghosts)


class MergeStage:
    """Bracket → :class:`HdrImage` for one calibrated response, on OpenCL or numpy."""

    name = "merge"

    def __init__(
        self,
        response: InverseResponse,
        noise: Noise | None = None,
        settings: MergeSettings | None = None,
        *,
        device: str | None = None,
    ) -> None:
        self.response = response
        self.settings = settings or MergeSettings()
        self.weighting = self.settings.weighting_for(noise)
        """The weighting in use, after ``auto`` is resolved."""
        self.noise: Noise = noise or NoiseModel()
        self.device = device
        self._tables: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._kernel: MergeKernel | None = None

    def _check(self, bracket: Bracket) -> None:
        if bracket.bit_depth != self.response.bit_depth:
            raise StationError(
                f"the bracket has {bracket.bit_depth}-bit codes but the calibration is for "
                f"{self.response.bit_depth}-bit codes"
            )
        if bracket.frames[0].pixels.ndim != 3 or bracket.frames[0].pixels.shape[2] != 3:
            raise StationError(f"bracket frames of shape {bracket.frames[0].pixels.shape} are not RGB")

    @staticmethod
    def _key(bracket: Bracket) -> tuple[float, ...]:
        return tuple(v for f in bracket.frames for v in (f.exposure_s, f.gain))

    def tables(self, bracket: Bracket) -> tuple[np.ndarray, np.ndarray]:
        """(frames, codes, 3, 5) float32 (w·L, w, w²σ², L, σ²) per code and channel, and the
        bounds (frames, 4, 3) float32 (:func:`frame_bounds`), both cached per exposure set: they
        depend on nothing else."""
        key = self._key(bracket)
        if key not in self._tables:
            if len(self._tables) > 16:
                self._tables.clear()
            per_frame = [
                np.stack(
                    merge_tables(self.response, self.noise, self.weighting, f.exposure_s, f.gain),
                    axis=-1,
                )
                for f in bracket.frames
            ]
            bounds = [frame_bounds(self.response, self.noise, f.exposure_s, f.gain) for f in bracket.frames]
            self._tables[key] = (
                np.ascontiguousarray(np.stack(per_frame), dtype=np.float32),
                np.ascontiguousarray(np.stack(bounds), dtype=np.float32),
            )
        return self._tables[key]

    def __call__(self, bracket: Bracket) -> HdrImage:
        self._check(bracket)
        settings = self.settings
        if settings.backend == "numpy":
            hdr = merge_reference(bracket, self.response, self.noise, self.weighting, settings=settings)
            assert hdr.variance is not None  # the reference always gives it
            return HdrImage(
                hdr.radiance.astype(np.float32),
                hdr.saturated,
                hdr.dark,
                hdr.sequence,
                hdr.variance.astype(np.float32),
                hdr.ghosted,
            )
        if self._kernel is None:
            self._kernel = MergeKernel(
                runtime(self.device),
                self.response.bit_depth,
                saturation_code(self.response.bit_depth),
                deghost=settings.deghost,
            )
        tables, bounds = self.tables(bracket)
        radiance, variance, flags = self._kernel(
            [f.pixels for f in bracket.frames],
            tables,
            bounds,
            self._key(bracket),
            reference_order(bracket),
            (settings.ghost_sigmas, settings.ghost_relative),
        )
        measured = flags & 3
        ghosted = (flags[..., 0] & 4) != 0 if settings.deghost else None
        return HdrImage(radiance, measured == 1, measured == 2, bracket.sequence, variance, ghosted)
