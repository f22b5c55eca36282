"""Mains flicker watched on the probe's frames, and the bracket made to suit it.

Every frame goes into a :class:`~station.hdr.flicker.FlickerDetector` (a few seconds'
window). Once every :data:`CHECK_S` a thread of its own makes the report again (0.1–0.3 s
of work, which the lighting thread must not wait for: on the lighting thread it took the
step-to-wall latency from ~0.15 s to ~0.5 s). The lighting uses the latest report: the
flicker is divided out of the frames before the merge
(:mod:`station.hdr.flicker_compensation`), and the bracket check allows for it, so a
flickering lamp no longer makes good brackets look like wrong exposures. The first time
flicker is found at a frequency, the exposures of one flicker period or longer move to whole
periods (:func:`~station.hdr.flicker.flicker_safe_exposures`), which see none of it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence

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

    def __init__(self, response: InverseResponse) -> None:
        self.detector = FlickerDetector(response)
        self.report: FlickerReport | None = None
        self.hz: float | None = None
        """The frequency the exposures were last moved for (None: none found yet)."""
        self._moved: tuple[float, ...] | None = None
        self._lock = threading.Lock()

    def add(self, frame: Frame) -> None:
        self.detector.add(frame)

    def watch(self, exposures_s: Sequence[float], stop: threading.Event) -> threading.Thread:
        """Renew the report every :data:`CHECK_S` in a thread of its own until ``stop``, for a
        bracket of ``exposures_s``: the report costs 0.1–0.3 s, which the lighting thread must
        not wait for."""

        def run() -> None:
            while not stop.wait(CHECK_S):
                self.refresh(exposures_s)

        thread = threading.Thread(target=run, name="mains-flicker", daemon=True)
        thread.start()
        return thread

    def refresh(self, exposures_s: Sequence[float]) -> None:
        """Make the report again; when it finds flicker at a new frequency, the exposures the
        bracket should move to wait in :meth:`moved`."""
        report = self.detector.report()
        hz = report.frequency_hz if report.flickering else None
        with self._lock:
            self.report = report
            if hz is None or hz == self.hz:
                return
            self.hz = hz
        moved = flicker_safe_exposures(exposures_s, hz, *EXPOSURE_LIMITS_S)
        log.info(
            "mains flicker at %g Hz (depth %.0f%%) on the probe: %s",
            hz,
            100 * report.depth,
            "exposures of a period or longer now take whole periods"
            if moved != tuple(exposures_s)
            else "no exposure of the bracket is a period long; it is divided out of the frames",
        )
        if moved != tuple(exposures_s):
            with self._lock:
                self._moved = moved

    def moved(self) -> tuple[float, ...] | None:
        """The exposures chosen for the flicker found, once (None: keep the bracket's)."""
        with self._lock:
            moved, self._moved = self._moved, None
        return moved
