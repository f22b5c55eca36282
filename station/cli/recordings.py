"""``station record`` and ``station replay``: make fixtures from any sources, and check them."""

from __future__ import annotations

import argparse

from station.cli.arguments import exposures
from station.core.errors import StationError
from station.loop.recording import record, verify_fixture

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    rec = commands.add_parser("record", help="record sources into a fixture folder")
    rec.add_argument("sources", nargs="+", metavar="SOURCE", help="source URIs, then the output folder")
    rec.add_argument("--frames", type=int, required=True, help="frames per subject (and brackets per camera)")
    rec.add_argument("--brackets", type=int, help="brackets per camera, when not --frames")
    rec.add_argument("--exposures", type=exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing folder")
    rec.set_defaults(handler=record_command)
    rep = commands.add_parser("replay", help="check a fixture by reading every frame, and describe it")
    rep.add_argument("fixture", help="fixture folder")
    rep.add_argument("--pace", action="store_true", help="read at the recorded pace")
    rep.set_defaults(handler=replay_command)


def record_command(args: argparse.Namespace) -> int:
    if len(args.sources) < 2:
        raise StationError("station record needs at least one SOURCE and an output folder")
    *sources, out = args.sources
    path = record(
        sources,
        args.frames,
        out,
        brackets=args.brackets,
        exposures_s=args.exposures,
        overwrite=args.overwrite,
    )
    print(f"recorded {len(sources)} source(s) into {path}")
    return 0


def replay_command(args: argparse.Namespace) -> int:
    for line in verify_fixture(args.fixture, pace=args.pace):
        print(line)
    return 0
