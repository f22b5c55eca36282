"""Take mains flicker out of a bracket's frames before they are merged.

A lamp flickering at 100 Hz is seen at a different phase by each short exposure, so its
merged radiance pulses from bracket to bracket by up to the flicker's depth (±50% at depth
0.5), and the merge's consistency test, seeing frames disagree far beyond their noise, keeps
only the reference frame there, whose phase is as arbitrary. The flicker report
(:class:`~station.hdr.flicker.FlickerReport`) knows, per block of the image, the depth and
phase of the modulation and hence the brightness factor each frame's exposure window saw
(:meth:`~station.hdr.flicker.FlickerReport.log_modulation`). The report fits the log of the
brightness, whose first harmonic for a lamp 1 + m·sin is m' = 2(1 − √(1 − m²))/m, so the
factor taken is the linear one, 1 + L/(1 + m'²/4) for a log modulation L of depth m': the
log's own exp would leave the lamp 6% dark at m = 0.5. Each frame's codes in the
flickering blocks are divided by that factor through the calibrated response and re-coded,
so the merge sees the lamp at its mean, as an eye does. Saturated codes stay saturated
(what lies above is unknown) and code 0 stays 0; the re-coding rounds to the nearest code,
which on a 10-bit response is well under the noise.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from station.core.calibration import InverseResponse, saturation_code
from station.core.frames import Bracket, Frame
from station.hdr.flicker import FlickerReport
from station.hdr.flicker_fit import block_ids

__all__ = ["MAX_AGE_S", "compensate_flicker"]

MAX_AGE_S = 2.0
"""How far past a report's newest frame its phase is run on: the watch renews it every second
(:mod:`station.loop.flicker_watch`); at 100 Hz, mains 0.05 Hz off drifts 72° in 2 s, and a
report older than that would correct the wrong phase."""


def _recoded(frame: Frame, factor: np.ndarray, where: np.ndarray, response: InverseResponse) -> Frame:
    codes = frame.pixels.copy()
    top = saturation_code(response.bit_depth)
    for channel in range(3):
        table = response.table[:, channel]
        plane = codes[..., channel]
        picked = where & (plane > 0) & (plane < top)
        wanted = table[plane[picked]] / factor[picked]
        upper = np.clip(np.searchsorted(table, wanted), 1, len(table) - 1)
        nearer = np.where(wanted - table[upper - 1] < table[upper] - wanted, upper - 1, upper)
        plane[picked] = np.minimum(nearer, top - 1)
    return replace(frame, pixels=codes)


def compensate_flicker(bracket: Bracket, response: InverseResponse, report: FlickerReport | None) -> Bracket:
    """The bracket with each frame's flicker divided out where ``report`` finds flicker; the
    bracket itself when it finds none, was made on frames of another size, or is more than
    :data:`MAX_AGE_S` older than the bracket."""
    if report is None or not report.flickering or report.shape != bracket.frames[0].pixels.shape[:2]:
        return bracket
    if max(frame.timestamp_s for frame in bracket.frames) > report.newest_s + MAX_AGE_S:
        return bracket  # its phase, run on that far, would miss by more than it corrects
    ids = block_ids(report.shape, report.grid)
    where = report.pixel_mask()
    best = report.best
    assert best is not None  # a flickering report has a best fit
    log_depth = np.where(best.flickering, best.depth, 0.0)
    frames = []
    for frame in bracket.frames:
        logged = report.log_modulation(frame.timestamp_s, frame.exposure_s)
        factor = (1.0 + logged / (1.0 + log_depth**2 / 4.0)).ravel()[ids]
        frames.append(_recoded(frame, factor, where, response))
    return Bracket.of(frames)
