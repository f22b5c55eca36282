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

Every estimate is tabulated per code for each (exposure, gain), so the per-frame work is
a table lookup and a sum: an OpenCL kernel (``kernels/merge.cl``) by default, or the
float64 numpy reference :func:`merge_reference`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from station.core.calibration import InverseResponse, Noise, NoiseModel, saturation_code
from station.core.errors import StationError
from station.core.frames import Bracket
from station.core.products import HdrImage
from station.core.registry import BACKENDS, Method, Registry, check_choice
from station.kernels.merge import MergeKernel
from station.kernels.runtime import runtime

__all__ = [
    "AUTO",
    "MIN_SNR",
    "WEIGHTINGS",
    "MergeSettings",
    "MergeStage",
    "merge_bounds",
    "merge_reference",
    "merge_tables",
    "usable_codes",
]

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


@dataclass(frozen=True)
class MergeSettings:
    """``[merge]``: how a bracket becomes radiance."""

    weighting: str = AUTO
    """How a bracket's codes are weighted: "auto" (noise where the calibration measured the
    camera's noise, else hat) or one of :data:`WEIGHTINGS`."""
    backend: str = "opencl"
    """One of :data:`~station.core.registry.BACKENDS`."""

    def __post_init__(self) -> None:
        if self.weighting != AUTO:
            WEIGHTINGS.check(self.weighting)
        check_choice("merge backend", self.backend, BACKENDS)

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
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(w·L, w, w²·σ², L) for every code and channel of one exposure, float64 (2**bits, 3); L,
    unweighted, is what a dark pixel keeps from the longest frame."""
    max_code = (1 << response.bit_depth) - 1
    codes = np.arange(max_code + 1, dtype=np.float64)
    scale = exposure_s * gain
    estimate = response.table / scale
    variance = noise.exposure_variance(response) / scale**2
    weights = np.where(
        usable_codes(response, noise), WEIGHTINGS.call(weighting, codes, variance, max_code), 0.0
    )
    spread = np.where(weights > 0, weights**2 * np.where(np.isfinite(variance), variance, 0.0), 0.0)
    return weights * estimate, weights, spread, estimate


def merge_bounds(response: InverseResponse, noise: Noise, bracket: Bracket) -> np.ndarray:
    """Per channel: the saturated lower bound, then the dark upper bound (the first usable code's
    exposure plus 3σ, in the longest frame: noise can put a pixel just above the floor under it)."""
    shortest, longest = bracket.frames[0], bracket.frames[-1]
    table = response.table
    high = table[saturation_code(response.bit_depth)] / (shortest.exposure_s * shortest.gain)
    usable = usable_codes(response, noise)
    if not usable.any(axis=0).all():
        raise StationError("no code of this calibration is above its noise floor; check its noise model")
    floor = table[usable.argmax(axis=0), np.arange(3)] * (1.0 + 3.0 / MIN_SNR)  # + 3σ at the floor
    low = floor / (longest.exposure_s * longest.gain)
    return np.concatenate([high, low])


def merge_reference(
    bracket: Bracket, response: InverseResponse, noise: Noise | None = None, weighting: str = AUTO
) -> HdrImage:
    """The float64 numpy merge, the reference the kernel is tested against (``auto`` weighting
    resolved as :class:`MergeSettings` does, before the assumed model stands in for no noise)."""
    weighting = MergeSettings(weighting).weighting_for(noise)
    noise = noise or NoiseModel()
    channel = np.arange(3)
    sums = np.zeros((2, 3, *bracket.frames[0].pixels.shape))  # (per channel, joint) × (num, den, spread)
    for frame in bracket.frames:
        tables = merge_tables(response, noise, weighting, frame.exposure_s, frame.gain)
        value, weight, spread = (table[frame.pixels, channel] for table in tables[:3])
        joint = np.all(weight > 0, axis=-1, keepdims=True)
        sums[0] += (value, weight, spread)
        sums[1] += (value * joint, weight * joint, spread * joint)
    together = np.all(sums[1, 1] > 0, axis=-1, keepdims=True)
    num, den, spread = np.where(together, sums[1], sums[0])
    unmeasured = den <= 0
    safe = np.where(unmeasured, 1.0, den)
    radiance = np.where(unmeasured, 0.0, num / safe)
    variance = np.where(unmeasured, 0.0, spread / safe**2)
    saturated = unmeasured & (bracket.frames[0].pixels >= saturation_code(response.bit_depth))
    dark = unmeasured & ~saturated
    bounds = merge_bounds(response, noise, bracket)
    longest = bracket.frames[-1]
    reading = response.table[longest.pixels, channel] / (longest.exposure_s * longest.gain)
    kept = np.minimum(reading, bounds[3:])  # the longest frame's own reading, at most the bound
    radiance = np.where(saturated, bounds[:3], np.where(dark, kept, radiance))
    variance = np.where(saturated, bounds[:3] ** 2, np.where(dark, bounds[3:] ** 2, variance))
    return HdrImage(radiance, saturated, dark, bracket.sequence, variance)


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
        """(frames, codes, 3, 4) float32 (w·L, w, w²σ², L) per code and channel, and the bounds
        (:func:`merge_bounds`), both cached per exposure set: they depend on nothing else."""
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
            self._tables[key] = (
                np.ascontiguousarray(np.stack(per_frame), dtype=np.float32),
                merge_bounds(self.response, self.noise, bracket),
            )
        return self._tables[key]

    def __call__(self, bracket: Bracket) -> HdrImage:
        self._check(bracket)
        if self.settings.backend == "numpy":
            hdr = merge_reference(bracket, self.response, self.noise, self.weighting)
            assert hdr.variance is not None  # the reference always gives it
            return HdrImage(
                hdr.radiance.astype(np.float32),
                hdr.saturated,
                hdr.dark,
                hdr.sequence,
                hdr.variance.astype(np.float32),
            )
        if self._kernel is None:
            self._kernel = MergeKernel(
                runtime(self.device), self.response.bit_depth, saturation_code(self.response.bit_depth)
            )
        tables, bounds = self.tables(bracket)
        radiance, variance, flags = self._kernel(
            [f.pixels for f in bracket.frames], tables, bounds, self._key(bracket)
        )
        return HdrImage(radiance, flags == 1, flags == 2, bracket.sequence, variance)
