"""Reopening a lost device with exponential backoff: the probe camera (lighting worker) and the
subject's depth camera (shading worker) both go through :func:`reopen_with_backoff`."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from station.core.errors import CameraDisconnected
from station.loop.settings import RunSettings
from station.loop.telemetry import Telemetry

__all__ = ["reopen_with_backoff"]


def reopen_with_backoff(
    name: str,
    reopen: Callable[[], None],
    error: CameraDisconnected,
    settings: RunSettings,
    telemetry: Telemetry,
    stop: threading.Event,
    consequence: str,
) -> bool:
    """Call ``reopen`` after ``settings.reconnect_first_s``, doubling the wait up to
    ``reconnect_max_s`` while it raises :class:`CameraDisconnected`; warn once (saying
    ``consequence``) and say when it is back. False when ``stop`` was set first."""
    telemetry.warn(f"{name} disconnected ({error}); {consequence}", key=f"camera {name}")
    lost = time.perf_counter()
    delay = settings.reconnect_first_s
    while not stop.wait(delay):
        try:
            reopen()
        except CameraDisconnected:
            delay = min(2 * delay, settings.reconnect_max_s)
            continue
        telemetry.resolve(f"camera {name}", f"{name} reconnected after {time.perf_counter() - lost:.1f} s")
        return True
    return False
