"""Ctrl-C and SIGTERM end a long run cleanly: the run is told to stop, and finishes its outputs.

A second Ctrl-C raises KeyboardInterrupt at once, for a shutdown that hangs. Signals land in
the main thread only, so elsewhere (a test running a session in a thread) nothing is set.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["stop_on_signals"]


@contextmanager
def stop_on_signals(stop: Callable[[str], None]) -> Iterator[None]:
    """Within the block, SIGTERM calls ``stop("terminate")`` and Ctrl-C ``stop("interrupt")``."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum: int, frame: FrameType | None) -> None:
        stop("terminate")

    def interrupt(signum: int, frame: FrameType | None) -> None:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # a second Ctrl-C: out at once
        stop("interrupt")

    previous = {
        number: signal.signal(number, handler)
        for number, handler in ((signal.SIGTERM, terminate), (signal.SIGINT, interrupt))
    }
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
