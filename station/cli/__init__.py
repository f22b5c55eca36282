"""The ``station`` command: one module per command group, each registering its sub-commands.

Every failure caused by input (a bad URI, a missing file, a bad config or value) is
printed as one sentence on stderr with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from station.cli import devices, hdr, lighting, live, probe, recordings, subject, tools
from station.cli.arguments import Parser
from station.core.errors import StationError

__all__ = ["build_parser", "main"]

GROUPS = (devices, recordings, live, hdr, probe, lighting, subject, tools)
"""The command groups, in the order ``--help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="station", description="Capture station for real-time image-based relighting.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in GROUPS:
        group.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if args.command == "record" and not any(e.startswith("-") for e in extra):
            args.sources += extra  # the output folder may follow --frames N
        elif extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        return int(args.handler(args))
    except StationError as exc:
        print(f"station: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader (e.g. `| head`) has gone; that is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        where = f" {exc.filename}" if exc.filename else ""
        print(f"station: error: {exc.strerror or exc}{':' if where else ''}{where}", file=sys.stderr)
        return 2
