"""Mains flicker watched on the probe's frames, and the bracket made to suit it.

Every frame goes into a :class:`~station.hdr.flicker.FlickerDetector` (a few seconds'
window). Once every :data:`CHECK_S` the lighting thread asks for its report (0.1–0.3 s of
work, so never per frame): the bracket check gets it, so a flickering lamp no longer makes
good brackets look like wrong exposures, and, the first time flicker is found at a
frequency, the exposures of one flicker period or longer are moved to whole periods
(:func:`~station.hdr.flicker.flicker_safe_exposures`), which see no flicker at all. Shorter
exposures cannot be; the pulsing they catch is averaged out by the temporal filter
(:mod:`station.lighting.temporal`), which learns it as the lamp's noise.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence

from station.core.calibration import InverseResponse
from station.core.frames import Frame
from station.hdr.flicker import FlickerDetector, FlickerReport, flicker_safe_exposures

__all__ = ["CHECK_S", "FlickerWatch"]

log = logging.getLogger(__name__)

CHECK_S = 1.0
"""How often the flicker report is made again."""
EXPOSURE_LIMITS_S = (1e-6, 1.0, 1e-6)
"""Shortest, longest and step of exposure assumed when moving exposures to whole periods; the
camera rounds to its own step (V4L2's 100 µs divides every period of 100 or 120 Hz)."""


class FlickerWatch:
    """The detector, its latest report and the exposures it chose; see the module docstring."""

    def __init__(self, response: InverseResponse, clock: Callable[[], float] = time.monotonic) -> None:
        self.detector = FlickerDetector(response)
        self.clock = clock
        self.report: FlickerReport | None = None
        self.hz: float | None = None
        """The frequency the exposures were last moved for (None: none found yet)."""
        self._checked_s = -float("inf")

    def add(self, frame: Frame) -> None:
        self.detector.add(frame)

    def check(self, exposures_s: Sequence[float]) -> tuple[float, ...] | None:
        """Renew the report when it is due; the exposures the bracket should move to when
        flicker was found at a new frequency, else None."""
        now = self.clock()
        if now - self._checked_s < CHECK_S:
            return None
        self._checked_s = now
        self.report = report = self.detector.report()
        hz = report.frequency_hz if report.flickering else None
        if hz is None or hz == self.hz:
            return None
        self.hz = hz
        moved = flicker_safe_exposures(exposures_s, hz, *EXPOSURE_LIMITS_S)
        log.info(
            "mains flicker at %g Hz (depth %.0f%%) on the probe: %s",
            hz,
            100 * report.depth,
            "exposures of a period or longer now take whole periods"
            if moved != tuple(exposures_s)
            else "no exposure of the bracket is a period long; the temporal filter averages it",
        )
        return moved if moved != tuple(exposures_s) else None
