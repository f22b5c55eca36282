"""The probe camera's own thread when it cycles exposures: every frame grabbed as it comes, so
the lighting thread, busy merging the last bracket, never makes the camera wait or miss a frame.

The pump keeps the :class:`~station.drivers.exposure_cycle.ExposureCycle` window and runs the
raw-frame change test (:class:`~station.hdr.frame_change.FrameChange`) on each frame. The
lighting thread asks :meth:`FramePump.take` for the newest window once the scene changed
beyond ``change_threshold`` or its refresh time came, whichever is first. A camera error
(a disconnect, the end of a recording) stops the pump and is raised in the lighting thread,
which reopens the camera and starts a new pump.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from station.core.frames import Bracket, Frame
from station.drivers.exposure_cycle import ExposureCycle
from station.hdr.frame_change import FrameChange

__all__ = ["FramePump"]

POLL_S = 0.05
"""How often a waiting lighting thread looks at its stop event."""


class FramePump:
    """A thread that grabs every frame of an exposure cycle; see the module docstring."""

    def __init__(
        self,
        cycle: ExposureCycle,
        change: FrameChange,
        change_threshold: float,
        on_frame: Callable[[Frame], None] | None = None,
    ) -> None:
        self.cycle, self.change, self.threshold = cycle, change, change_threshold
        self.on_frame = on_frame
        """Called with every frame in the pump's thread (the mains-flicker detector listens)."""
        self._ready = threading.Condition()
        self._halt = threading.Event()
        self._error: BaseException | None = None
        self._changed = False
        self._fresh = False
        self._retarget: tuple[float, ...] | None = None
        self._thread = threading.Thread(target=self._run, name="probe-frames", daemon=True)

    def start(self) -> FramePump:
        self._thread.start()
        return self

    def close(self) -> None:
        self._halt.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while not self._halt.is_set():
            try:
                self._step()
            except Exception as error:  # handed to the lighting thread, which knows what to do
                with self._ready:
                    self._error = error
                    self._ready.notify_all()
                return

    def _step(self) -> None:
        with self._ready:
            if self._retarget is not None:
                self.cycle.retarget(self._retarget)
                self._retarget = None
        frame = self.cycle.grab()
        if self.on_frame is not None:
            self.on_frame(frame)
        with self._ready:
            self.cycle.keep(frame)
            change = self.change.observe(frame)
            self._changed |= change is not None and change > self.threshold
            self._fresh = True
            self._ready.notify_all()

    def retarget(self, exposures_s: tuple[float, ...]) -> None:
        """Cycle through other exposures from the pump's next frame on (the pump thread makes
        the change, between two grabs, so no frame is kept against the wrong exposures)."""
        with self._ready:
            self._retarget = exposures_s

    def take(self, refresh_at: float, stop: threading.Event) -> Bracket | None:
        """The newest window once the scene changed or ``refresh_at`` (monotonic) passed, and
        a frame came since the last take; None on a stop. A camera error is raised here."""
        with self._ready:
            while not stop.is_set():
                if self._error is not None:
                    raise self._error
                due = self._changed or time.monotonic() >= refresh_at
                bracket = self.cycle.bracket() if self._fresh and due else None
                if bracket is not None:
                    self._changed = self._fresh = False
                    self.change.mark()
                    return bracket
                self._ready.wait(POLL_S)
        return None
