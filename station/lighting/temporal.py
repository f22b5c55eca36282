"""Smooth the environment map over time without slowing a real change: the temporal filter.

Each lighting update measures the map afresh, with the camera's noise in it, so a wall lit
from every update would shimmer; a plain running mean would hide the noise but let a lamp
switched on fade in over its window. The filter does both jobs per block of texels: it
compares each block's luminous power with the filtered map's, in units of that block's own
noise (the running RMS of its changes, a passed change counted at a quarter of the rate and
capped; never below the map's median block), and

- passes a block whose change is beyond ``pass_sigma`` noise σ at once (a step, a sun moving
  into the block), with its neighbours;
- smooths a block that changed within its noise with a running mean of time constant
  ``smoothing_s``, so noise, and the pulsing of mains flicker caught by short exposures, is
  averaged away;
- blends in between, so a change near the threshold is neither held back nor let through whole.

Everything downstream (the irradiance map, SH9, the prefiltered specular map and the lights'
powers) is linear in the map, so a filtered map filters them all alike. Bypassed
(``smoothing_s = 0``), every update is the bracket's own map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from station.core.colour import LUMINANCE
from station.core.errors import StationError
from station.core.products import EnvironmentMap

__all__ = ["BLOCK", "TemporalFilter", "TemporalSettings", "block_power"]

BLOCK = 8
"""Texels per block side: what :func:`station.loop.pipeline.probe_change` compares too."""
BLEND_FROM_SIGMA = 2.0
"""A block's change under this many noise σ is smoothed fully; from here to ``pass_sigma`` it
is blended towards passing."""
NOISE_RATE = 0.1
"""The share of each still update's change that goes into a block's running noise."""
PASSED_RATE = 0.25
"""A passed block's change goes into its noise at this fraction of the rate, and only up to
``pass_sigma`` times its noise: a step raises the block's σ by a sixth at most, while a
change that recurs every update (flicker the compensation missed) is learnt as noise within
a second or two, and then smoothed."""
PRIOR_NOISE = 0.02
"""A block's relative noise before any change is seen: two brackets of a still scene differ
by 1.5% on blocks of 8² texels (:func:`station.loop.pipeline.probe_change`); the running RMS
takes over within a few updates. Taking the first change itself would mistake a step that
comes second for noise."""
DARK_SHARE = 1e-3
"""Blocks darker than this share of the mean block compare on that floor, not on their own
power, so a black block's relative change does not divide by zero."""


@dataclass(frozen=True)
class TemporalSettings:
    """``[temporal]``: how the environment map is smoothed between lighting updates."""

    smoothing_s: float = 0.2
    """Time constant of the running mean applied to changes within the noise (0: no filter)."""
    pass_sigma: float = 4.0
    """A block that changed by more than this many times its noise takes the new map at once."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.smoothing_s) and self.smoothing_s >= 0):
            raise StationError(f"[temporal] smoothing_s = {self.smoothing_s} must be finite and not negative")
        if not (math.isfinite(self.pass_sigma) and self.pass_sigma > BLEND_FROM_SIGMA):
            raise StationError(
                f"[temporal] pass_sigma = {self.pass_sigma} must be finite and above {BLEND_FROM_SIGMA:g}"
            )


def block_power(radiance: np.ndarray, solid: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """Luminous power of a lat-long map on blocks of ``block``² texels, float64: blocks average
    the camera's noise away while a sun that moves by a block still counts in full."""
    height, width = solid.shape
    luminous = (radiance.astype(np.float64) @ LUMINANCE) * solid
    return cv2.resize(luminous, (width // block, height // block), interpolation=cv2.INTER_AREA)


class TemporalFilter:
    """EnvironmentMap at a time → the filtered map; state is kept per map size. The share of
    blocks passed at the last update is :attr:`passed`."""

    name = "temporal"

    def __init__(self, settings: TemporalSettings | None = None) -> None:
        self.settings = settings or TemporalSettings()
        self._state: np.ndarray | None = None
        self._noise_var: np.ndarray | None = None
        self._time_s = 0.0
        self.passed = 1.0

    def reset(self) -> None:
        """Forget the past: the next map is taken as it is."""
        self._state = None
        self._noise_var = None

    def __call__(self, env: EnvironmentMap, time_s: float) -> EnvironmentMap:
        if self.settings.smoothing_s == 0:
            return env
        radiance = env.radiance.astype(np.float32, copy=False)
        state = self._state
        if state is None or state.shape != radiance.shape or not time_s > self._time_s:
            self._state, self._noise_var, self._time_s, self.passed = radiance.copy(), None, time_s, 1.0
            return env
        alpha = self._texel_weights(radiance, state, env.solid_angle_sr, time_s - self._time_s)
        state += alpha[..., None] * (radiance - state)
        self._time_s = time_s
        return replace(env, radiance=state.copy())

    def _texel_weights(
        self, radiance: np.ndarray, state: np.ndarray, solid: np.ndarray, dt_s: float
    ) -> np.ndarray:
        """How far each texel moves to the new map: 1 for a block changed beyond its noise."""
        new, old = block_power(radiance, solid), block_power(state, solid)
        change = (new - old) / np.maximum(old, DARK_SHARE * max(float(old.mean()), 1e-30))
        squared = change.astype(np.float64) ** 2
        if self._noise_var is None:
            self._noise_var = np.full_like(squared, PRIOR_NOISE**2)
        noise = np.sqrt(self._noise_var)
        sigma = np.maximum(noise, np.median(noise))
        z = np.abs(change) / np.maximum(sigma, 1e-12)
        span = self.settings.pass_sigma - BLEND_FROM_SIGMA
        ramp = np.clip((z - BLEND_FROM_SIGMA) / span, 0.0, 1.0)
        ramp = ramp * ramp * (3.0 - 2.0 * ramp)
        floor = 1.0 - math.exp(-dt_s / self.settings.smoothing_s)
        weight = floor + (1.0 - floor) * ramp
        passed = ramp >= 1.0
        rate = np.where(passed, NOISE_RATE * PASSED_RATE, NOISE_RATE)
        bounded = np.minimum(squared, (self.settings.pass_sigma * sigma) ** 2)
        self._noise_var += rate * (bounded - self._noise_var)
        self.passed = float(passed.mean())
        weight = cv2.dilate(weight.astype(np.float32), np.ones((3, 3), np.uint8))
        height, width = solid.shape
        return cv2.resize(weight, (width, height), interpolation=cv2.INTER_NEAREST)
