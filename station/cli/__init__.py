"""The ``station`` command: one module per command group, each registering its sub-commands.

One grammar: every file or URI a command reads or writes is a named option; the only
positionals are the sub-command and ``bench NAME``. The old positional spellings still work,
with a deprecation warning, for one release (:func:`station.cli.arguments.resolve_inputs`).
Exit codes: 2 for bad input (one sentence on stderr, never a traceback: a StationError, or
a file that is missing, refused or of the wrong kind), 1 for a runtime failure (a device, the
disk, or an internal error; ``-v`` shows its traceback), 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import sys
import traceback
from collections.abc import Sequence

import station
from station.cli import config, devices, hdr, hull, lighting, live, probe, recordings, sites, subject, tools
from station.cli.arguments import HelpFormatter, Parser, RawHelpFormatter, resolve_inputs
from station.core.console import configure
from station.core.errors import EXIT_INTERRUPTED, StationError

__all__ = ["build_parser", "main", "version"]

GROUPS = (devices, recordings, live, sites, hdr, probe, lighting, subject, hull, tools, config)
"""The command groups, in the order ``--help`` lists them."""

INPUT_ERRORS = (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError, FileExistsError)
"""The OSErrors that are the input's fault (exit code 2); any other (a full disk, an I/O error)
is a runtime failure (exit code 1)."""

EPILOG = """\
grammar: every file or URI a command reads or writes is a named option (--camera, --subject,
  --image, --probe, --env, --depth, --fixture, --source, --out, ...); the only positionals are
  the command and `bench NAME`. The positional spellings of before (merge URI, unwrap PROBE,
  ball IMAGE, record SOURCE... DIR, replay FIXTURE) still work in this release, with a warning.

-v and -q go before or after the command: -v adds debug logs and tracebacks, -q leaves only
  warnings, -qq only errors. Results go to stdout; logs, warnings and progress to stderr.

exit codes:
  0    done
  1    a runtime failure (a device, the disk, or an internal error: rerun with -v for its traceback)
  2    bad input or usage, said in one sentence on stderr
  130  interrupted (Ctrl-C)
"""


def version() -> str:
    """The installed distribution's version, or the source tree's where it is not installed."""
    try:
        return importlib.metadata.version("station")
    except importlib.metadata.PackageNotFoundError:
        return station.__version__


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="station",
        description="Capture station for real-time image-based relighting.",
        epilog=EPILOG,
        formatter_class=RawHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    _add_verbosity(parser, "")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    for group in GROUPS:
        group.register(commands)
    for command in commands.choices.values():
        _add_verbosity(command, "_after")
        kind = command.formatter_class
        raw = isinstance(kind, type) and issubclass(kind, argparse.RawDescriptionHelpFormatter)
        command.formatter_class = RawHelpFormatter if raw else HelpFormatter
    return parser


def _add_verbosity(parser: argparse.ArgumentParser, suffix: str) -> None:
    """``-v``/``-q``, counted apart before and after the command (argparse would let the
    command's count replace the one before it) and added up by :func:`main`."""
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        dest=f"verbose{suffix}",
        help="more log lines (repeatable)",
    )
    parser.add_argument(
        "-q", "--quiet", action="count", default=0, dest=f"quiet{suffix}", help="fewer log lines (repeatable)"
    )


def main(argv: Sequence[str] | None = None) -> int:
    verbosity = 0
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        verbosity = args.verbose + args.verbose_after - args.quiet - args.quiet_after
        configure(verbosity)
        resolve_inputs(args, extra)
        return int(args.handler(args))
    except StationError as exc:
        print(f"station: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("station: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader (e.g. `| head`) has gone; that is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        bad_input = isinstance(exc, INPUT_ERRORS)
        if verbosity > 0 and not bad_input:
            traceback.print_exc()
        where = f": {exc.filename}" if exc.filename else ""
        print(f"station: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2 if bad_input else 1
    except Exception as exc:  # a bug, not the input: say so in one sentence, the traceback on -v
        if verbosity > 0:
            traceback.print_exc()
        hint = "" if verbosity > 0 else " (rerun with -v for the traceback)"
        print(f"station: error: internal error: {type(exc).__name__}: {exc}{hint}", file=sys.stderr)
        return 1
