"""A one-line progress bar on stderr: redrawn in place on a terminal, one line per step in a log."""

from __future__ import annotations

import sys

__all__ = ["Progress"]


class Progress:
    """``with Progress(total, "calibrate") as bar: bar.step("capturing")``."""

    def __init__(self, total: int, label: str, width: int = 24) -> None:
        self.total = max(total, 1)
        self.label = label
        self.width = width
        self.done = 0
        self.tty = sys.stderr.isatty()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.tty:
            print(file=sys.stderr)

    def step(self, what: str) -> None:
        self.done = min(self.done + 1, self.total)
        filled = round(self.width * self.done / self.total)
        line = f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} {what}"
        if self.tty:
            print(f"\r{line}\x1b[K", end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)
