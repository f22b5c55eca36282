"""What the benchmark scripts share: their command line, their tables, and measuring on every
OpenCL device.

Each benchmark is a module run as ``python -m station.bench.MODULE`` (``station bench NAME``
starts it so), in a process of its own, since a process keeps the OpenCL device it first chose.
Its tables go to stdout (:func:`print_table`); its progress bar (one step per measurement,
:func:`station.core.console.progress`) and its log go to stderr, so ``station bench kernels >
kernels.txt`` keeps the tables alone.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from collections.abc import Iterable, Sequence

from station.core.console import configure
from station.kernels.device import ENV_VAR, list_devices

__all__ = [
    "arguments",
    "format_table",
    "on_every_device",
    "parse",
    "parse_arguments",
    "print_table",
    "verbosity_flags",
]

_NUMBER = re.compile(r"^[-+]?(\d|\.\d)")
"""A cell that starts like a number (``12.5 ms``, ``-0.3%``, ``48%``) is right-aligned."""


def arguments(doc: str, repeats: int, *, per_device: bool = False) -> argparse.ArgumentParser:
    """The script's parser: its docstring's first line, ``--repeats`` (default ``repeats``),
    ``-q`` (no progress bar; twice, no log either), ``-v`` (debug logs too) and, for a script
    measured on every device, ``--here`` (this process's device only)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument("-q", "--quiet", action="count", default=0, help="no progress bar (twice: no log)")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="debug logs too")
    if per_device:
        parser.add_argument(
            "--here", action="store_true", help="measure only the device this process selects"
        )
    return parser


def parse_arguments(doc: str, repeats: int, *, per_device: bool = False) -> argparse.Namespace:
    """The arguments of :func:`arguments`, parsed, with the stderr console set up for them."""
    return parse(arguments(doc, repeats, per_device=per_device))


def parse(parser: argparse.ArgumentParser) -> argparse.Namespace:
    """The command line parsed by ``parser`` (one of :func:`arguments`, with a script's own
    options added), with the stderr console set up for its ``-v``/``-q``."""
    args = parser.parse_args()
    configure(args.verbose - args.quiet)
    return args


def verbosity_flags(args: argparse.Namespace) -> list[str]:
    """The ``-q``/``-v`` of ``args`` again, for a script's own processes (one per device)."""
    return ["-q"] * args.quiet + ["-v"] * args.verbose


def format_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """``rows`` under ``header`` as aligned columns two spaces apart: columns of numbers (a cell
    may carry its unit, ``12.5 ms``, ``48%``) right-aligned, columns of words left-aligned.
    Floats not formatted by the caller get 4 significant digits."""
    cells = [[_text(cell) for cell in row] for row in rows]
    if any(len(row) != len(header) for row in cells):
        raise ValueError(f"every row needs {len(header)} cells, one per column of {list(header)}")
    columns = list(zip(header, *cells, strict=True))
    widths = [max(len(cell) for cell in column) for column in columns]
    numeric = [all(_NUMBER.match(cell) or not cell for cell in column[1:]) for column in columns]
    lines = []
    for row in [list(header), *cells]:
        parts = [
            cell.rjust(width) if right else cell.ljust(width)
            for cell, width, right in zip(row, widths, numeric, strict=True)
        ]
        lines.append("  ".join(parts).rstrip())
    return "\n".join(lines)


def print_table(title: str, header: Sequence[str], rows: Iterable[Sequence[object]]) -> None:
    """The table of :func:`format_table` on stdout under its title, with a blank line before."""
    print(f"\n{title}\n{format_table(header, rows)}", flush=True)


def _text(cell: object) -> str:
    return f"{cell:.4g}" if isinstance(cell, float) else str(cell)


def on_every_device(module: str, argv: list[str]) -> None:
    """Run ``python -m MODULE --here ARGV`` once per OpenCL device, each in a process of its own
    with STATION_CL_DEVICE naming the device (a process keeps the device it first chose)."""
    for info in list_devices():
        env = {**os.environ, ENV_VAR: info.device}
        subprocess.run([sys.executable, "-m", module, "--here", *argv], env=env, check=False)
