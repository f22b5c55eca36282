"""What the station shows a person on stderr, through rich: log lines, progress bars and the
live loop's status line, all on one console so that a log line never tears a bar.

Results (a file written, a URL to open, a summary) go to stdout with ``print``; everything
here goes to stderr. :func:`configure` is called once by the CLI with the ``-v``/``-q`` count;
library code only logs (``logging.getLogger(__name__)``) and opens bars, and a program that
never calls :func:`configure` (a test, a benchmark) gets warnings and no bars.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.text import Text

__all__ = ["ProgressBar", "StatusLine", "configure", "console", "progress", "shows_progress"]

console = Console(stderr=True, highlight=False, soft_wrap=True)
"""The one stderr console; a terminal gets bars redrawn in place, a log file one line per step."""

_show_progress = False


class _ConsoleHandler(logging.Handler):
    """A log record as one line, ``station: warning: …``, printed above any live bar."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = self.format(record)
            level = record.levelname.lower()
            prefix = "" if record.levelno == logging.INFO else f"{level}: "
            console.print(Text(f"station: {prefix}{message}"))
        except Exception:  # a handler must not raise (logging's own rule)
            self.handleError(record)


def configure(verbosity: int = 0) -> None:
    """Set the station's log level from ``-v`` (positive) and ``-q`` (negative) counts:
    0 shows info, warnings and progress; -1 only warnings; -2 only errors; 1 adds debug."""
    global _show_progress
    level = {-2: logging.ERROR, -1: logging.WARNING, 0: logging.INFO}.get(max(verbosity, -2), logging.DEBUG)
    root = logging.getLogger("station")
    root.handlers[:] = [_ConsoleHandler()]
    root.setLevel(level)
    root.propagate = False
    _show_progress = verbosity >= 0


def shows_progress() -> bool:
    """Whether bars and the status line are shown (the CLI without ``-q``)."""
    return _show_progress


class ProgressBar:
    """One task's bar: ``bar.step("fitting")`` moves it one step and names what runs now;
    ``bar.advance(n)`` moves it ``n`` without renaming, and ``bar.advance(0, "fitting")`` names
    what starts without moving. In a log (stderr not a terminal) each naming is one line, and a
    move without a name prints nothing."""

    def __init__(self, progress: Progress | None, total: int, label: str) -> None:
        self._progress = progress
        self._label = label
        self._task = None if progress is None else progress.add_task(label, total=max(total, 1), what="")

    def step(self, what: str = "") -> None:
        self.advance(1, what)

    def advance(self, steps: float = 1, what: str | None = None) -> None:
        if self._progress is None or self._task is None:
            return
        if what is None:
            self._progress.update(self._task, advance=steps)
        else:
            self._progress.update(self._task, advance=steps, what=what)
        if what and not console.is_terminal:
            task = self._progress.tasks[self._task]
            console.print(Text(f"{self._label} {task.completed:g}/{task.total:g} {task.fields['what']}"))


@contextmanager
def progress(total: int, label: str) -> Iterator[ProgressBar]:
    """A bar of ``total`` steps labelled ``label``, shown only where :func:`shows_progress`; on a
    terminal it is redrawn in place, elsewhere each step is a line of its own."""
    if not _show_progress:
        yield ProgressBar(None, total, label)
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[what]}"),
    )
    with Progress(
        *columns,
        console=console,
        transient=False,
        disable=not console.is_terminal,
        redirect_stdout=_stdout_is_terminal(),
    ) as bar:
        yield ProgressBar(bar, total, label)


def _stdout_is_terminal() -> bool:
    """Whether results printed while a bar runs may pass through the stderr console: only when
    stdout is a terminal too (they then appear above the bar); a piped or redirected stdout
    keeps every result, untouched by the bar."""
    isatty = getattr(sys.stdout, "isatty", None)
    return bool(isatty and isatty())


class StatusLine:
    """The live loop's once-a-second line: rewritten in place on a terminal, one line per update
    in a log; log lines printed meanwhile appear above it."""

    def __init__(self) -> None:
        self._live: Live | None = None

    def __enter__(self) -> StatusLine:
        if _show_progress and console.is_terminal:
            self._live = Live(
                Text(""),
                console=console,
                auto_refresh=False,
                transient=True,
                redirect_stdout=_stdout_is_terminal(),
                redirect_stderr=False,
            )
            self._live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None

    def show(self, line: str) -> None:
        if not _show_progress:
            return
        if self._live is not None:
            self._live.update(Text(line), refresh=True)
        else:
            console.print(Text(line))
