"""``station record`` and ``station replay``: make fixtures from any sources (Site A's lighting
included), and check them."""

from __future__ import annotations

import argparse

from station.cli.arguments import add_input, exposures
from station.drivers.fixture import MAX_BRACKETS
from station.drivers.replay import MAX_GAP_S
from station.loop.recording import record, verify_fixture

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    rec = commands.add_parser("record", help="record sources into a fixture folder")
    add_input(
        rec,
        "--source",
        "SOURCE",
        "source URI, repeatable: a camera, a subject, or Site A's tcp://HOST:PORT (station publish)",
        old=True,
        repeated=True,
        last="out",
    )
    add_input(rec, "--out", "DIR", "fixture folder to write, or FILE.bag for one realsense:// camera")
    add_input(
        rec,
        "--keys",
        "DIR",
        "Site B's key folder from station keys, for a tcp:// source off this machine",
        needed=False,
    )
    rec.add_argument(
        "--frames",
        type=int,
        required=True,
        help="frames per subject and messages per lighting source (and brackets per camera)",
    )
    rec.add_argument("--brackets", type=int, help="brackets per camera, when not --frames")
    rec.add_argument("--exposures", type=exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing folder")
    rec.set_defaults(handler=record_command)
    rep = commands.add_parser("replay", help="check a fixture by reading every frame, and describe it")
    add_input(rep, "--fixture", "DIR", "fixture folder", old=True)
    rep.add_argument(
        "--pace",
        action="store_true",
        help=f"read at the recorded pace (gaps over {MAX_GAP_S:g} s play as {MAX_GAP_S:g} s)",
    )
    rep.add_argument(
        "--max-brackets",
        type=int,
        default=MAX_BRACKETS,
        metavar="N",
        help="most brackets (or subject frames, or lighting messages) a stream may list",
    )
    rep.set_defaults(handler=replay_command)


def record_command(args: argparse.Namespace) -> int:
    path = record(
        args.source,
        args.frames,
        args.out,
        brackets=args.brackets,
        exposures_s=args.exposures,
        overwrite=args.overwrite,
        keys=args.keys,
    )
    print(f"recorded {len(args.source)} source(s) into {path}")
    return 0


def replay_command(args: argparse.Namespace) -> int:
    for line in verify_fixture(args.fixture, pace=args.pace, max_brackets=args.max_brackets):
        print(line)
    return 0
