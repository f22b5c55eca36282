"""How well a response explains a bracket it was not necessarily fitted to: the cross-exposure
consistency, in stops."""

from __future__ import annotations

import itertools

import numpy as np

from station.core.calibration import InverseResponse
from station.core.frames import Bracket

__all__ = ["cross_exposure_consistency"]


def cross_exposure_consistency(bracket: Bracket, response: InverseResponse) -> tuple[float, float, float]:
    """Per channel, the RMS in stops of (g(Z_a) − g(Z_b)) − log(t_a / t_b) over well-exposed pixel pairs.

    Pairs are the same pixel in consecutive exposures with both codes between 10% and 95% of
    full scale (10% clears black pedestals such as Memorial's ~17 of 255); g = log of the
    inverse response. A perfect response leaves only noise, flare and misregistration.
    """
    max_code = bracket.frames[0].max_code
    log_table = np.log2(np.maximum(response.table, 1e-300))
    channel = np.arange(3)
    errors: list[list[np.ndarray]] = [[], [], []]
    for a, b in itertools.pairwise(bracket.frames):
        za, zb = a.pixels.reshape(-1, 3), b.pixels.reshape(-1, 3)
        low, high = 0.10 * max_code, 0.95 * max_code
        good = (za > low) & (za < high) & (zb > low) & (zb < high)
        diff = (
            log_table[za, channel]
            - log_table[zb, channel]
            - np.log2((a.exposure_s * a.gain) / (b.exposure_s * b.gain))
        )
        for c in range(3):
            errors[c].append(diff[good[:, c], c])
    rms = []
    for c in range(3):
        values = np.concatenate(errors[c]) if errors[c] else np.zeros(0)
        rms.append(float(np.sqrt(np.mean(values**2))) if values.size else float("nan"))
    return tuple(rms)  # type: ignore[return-value]
