"""Errors that reach the user as one sentence and exit code 2, and the exit codes of a stop.

Every module raises :class:`StationError` (or a subclass) for bad input, so the CLI
can print the message without a traceback. Programming errors stay ordinary
exceptions and keep their tracebacks. A write that fails is
:class:`station.core.atomic.WriteError` (exit code 1).
"""

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "CameraDisconnected",
    "EndOfStream",
    "FixtureError",
    "StaleFrameError",
    "StationError",
]

EXIT_INTERRUPTED = 130
"""The exit code of a command ended by Ctrl-C (128 + SIGINT, as shells use)."""
EXIT_TERMINATED = 0
"""The exit code of a command ended by SIGTERM: a clean stop the operator asked for."""


class StationError(Exception):
    """Bad input or a refused operation, explained in one sentence."""


class FixtureError(StationError):
    """A recorded fixture is missing, truncated or corrupt; the message names the file."""


class StaleFrameError(StationError):
    """A camera kept delivering frames with the old exposure after a change."""


class CameraDisconnected(StationError):  # noqa: N818 - a device state, named as the operator says it
    """A camera went away (unplugged, timed out); ``Camera.reopen`` may bring it back."""


class EndOfStream(Exception):  # noqa: N818 - an ending, not an error
    """A finite source (replay, files) has no more frames; not an error."""
