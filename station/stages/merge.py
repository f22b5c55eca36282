"""Merge an exposure bracket into linear HDR radiance (Debevec & Malik 1997, eq. 6).

This is the spine's simple merger: per-channel hat weights over the usable code
range, times the exposure time (longer exposures carry more photons, so less relative
noise; plain hat weights let the noisy short frames dominate), through a calibrated
inverse response table. Radiance is relative sensor
exposure per second. A channel saturated in every exposure gets the lower bound
from the shortest one, a channel dark in every exposure the upper bound from the
longest one; both are flagged, never left as a silent 0 or inf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.calibration import InverseResponse
from station.errors import StationError
from station.frames import Bracket

__all__ = ["USABLE_CODES", "HdrImage", "MergeStage"]

USABLE_CODES = (0.02, 0.95)
"""Codes below 2% (noise floor) or above 95% (shoulder and clipping) of full scale carry no weight."""


@dataclass(frozen=True)
class HdrImage:
    """Linear radiance (H, W, 3) float32 and per-channel flags of pixels that no exposure measured."""

    radiance: np.ndarray
    saturated: np.ndarray
    dark: np.ndarray
    sequence: int


class MergeStage:
    """Bracket → :class:`HdrImage` through a fixed inverse response."""

    name = "merge"

    def __init__(self, response: InverseResponse) -> None:
        self.response = response
        max_code = (1 << response.bit_depth) - 1
        codes = np.arange(max_code + 1) / max_code
        low, high = USABLE_CODES
        self.low_code, self.high_code = int(np.ceil(low * max_code)), int(np.floor(high * max_code))
        self.weights = np.clip(np.minimum(codes - low, high - codes), 0.0, None).astype(np.float32)
        self.exposure = response.table.astype(np.float32)

    def __call__(self, bracket: Bracket) -> HdrImage:
        if bracket.bit_depth != self.response.bit_depth:
            raise StationError(
                f"the bracket has {bracket.bit_depth}-bit codes but the calibration is for "
                f"{self.response.bit_depth}-bit codes"
            )
        shape = bracket.frames[0].pixels.shape
        total = np.zeros(shape, dtype=np.float32)
        weight_sum = np.zeros(shape, dtype=np.float32)
        channel = np.arange(3)
        for frame in bracket.frames:
            codes = frame.pixels
            w = self.weights[codes] * np.float32(frame.exposure_s * frame.gain)
            total += w * (self.exposure[codes, channel] / np.float32(frame.exposure_s * frame.gain))
            weight_sum += w
        shortest, longest = bracket.frames[0], bracket.frames[-1]
        unmeasured = weight_sum <= 0
        saturated = unmeasured & (shortest.pixels >= self.high_code)
        dark = unmeasured & ~saturated
        bound_high = self.exposure[self.high_code] / np.float32(shortest.exposure_s * shortest.gain)
        bound_low = self.exposure[self.low_code] / np.float32(longest.exposure_s * longest.gain)
        radiance = np.where(unmeasured, 0.0, total / np.where(unmeasured, 1.0, weight_sum))
        radiance = np.where(saturated, bound_high, radiance)
        radiance = np.where(dark, bound_low, radiance).astype(np.float32)
        return HdrImage(radiance=radiance, saturated=saturated, dark=dark, sequence=bracket.sequence)
