"""The ``station`` command's entry point (and ``python -m station``'s): signals are handled from
its first instruction, before the command line's heavy imports (numpy, OpenCV, PyOpenCL take
about 2.5 s cold), which a SIGTERM would otherwise end with −15 and no clean-up.

SIGTERM raises :class:`Terminated` in the main thread until the live loop takes the signal over
(:mod:`station.loop.session` stops the loop cleanly instead); it unwinds like any exception, so
a file being written is removed (:class:`~station.core.atomic.atomic_path`) and walls close,
and the command exits 0: a stop the operator asked for, with nothing half-written. Ctrl-C
raises KeyboardInterrupt (Python's own handler) and exits 130. During the imports both signals
are held and acted on once they are done (:func:`_import_command_line`). Once
the command has returned, a SIGTERM is ignored: the work is done, and Python's shutdown would
otherwise put back the default action and end the process with −15 after all.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Sequence
from types import FrameType
from typing import NoReturn

from station.core.errors import EXIT_INTERRUPTED, EXIT_TERMINATED

__all__ = ["Terminated", "main"]


class Terminated(BaseException):
    """SIGTERM arrived: unwind and exit :data:`EXIT_TERMINATED` (a BaseException, so that no
    ``except Exception`` on the way takes it for a failure)."""


def _terminate(signum: int, frame: FrameType | None) -> None:
    """Start the clean stop once: a second SIGTERM must not cut the clean-up short."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Install the signal handling, then import and run the command line."""
    cli_main = _import_command_line()
    try:
        code = cli_main(argv)
    except Terminated:
        print("station: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:  # before the command line's own handling; it catches it after that
        print("station: interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    finally:  # done: Python's shutdown would restore the default (-15) while PoCL and threads end
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if code == EXIT_INTERRUPTED:
        _leave_interrupted()
    return code


def _import_command_line() -> Callable[[Sequence[str] | None], int]:
    """The command line's ``main``, imported with SIGINT and SIGTERM held until the imports are
    done: an exception raised inside a native module's initialisation (OpenImageIO's nanobind
    enums, seen in CI) aborts the process (−6) instead of unwinding. A signal that came meanwhile
    is acted on as soon as they are."""
    held: list[int] = []
    interrupt = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    signal.signal(signal.SIGTERM, lambda signum, frame: held.append(signum))
    try:
        from station.cli import main as cli_main
    finally:
        signal.signal(signal.SIGINT, interrupt)
        signal.signal(signal.SIGTERM, _terminate)
    if signal.SIGTERM in held:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        print("station: terminated", file=sys.stderr)
        sys.exit(EXIT_TERMINATED)
    if held:
        print("station: interrupted", file=sys.stderr)
        _leave_interrupted()
    return cli_main


def _leave_interrupted() -> NoReturn:
    """Exit 130 at once, the outputs being finalised already. A process that took Ctrl-C was
    seen to end with −2 instead (twice, under load, after printing "station: interrupted"):
    CPython ends a process whose KeyboardInterrupt it counts unhandled by re-raising SIGINT at
    shutdown, so the code is not left to the interpreter's shutdown."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a reader that left, a stream closed
            stream.flush()
    os._exit(EXIT_INTERRUPTED)
