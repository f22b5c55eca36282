"""``station run`` and ``station demo``: the live loop from options and a config file, and the
loop on the bundled fixture with a contact sheet."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from station.cli.arguments import exposures
from station.core.checkout import DEMO_FIXTURE
from station.core.errors import StationError
from station.core.formats import save_json
from station.loop.config import describe, load_config
from station.loop.session import run_session
from station.walls.contact_sheet import write_contact_sheet

__all__ = ["register"]

CONFIG_HELP = "TOML file with options, one [section] per stage (see station.loop.settings)"


def register(commands: argparse._SubParsersAction) -> None:
    sections = f"config file sections, keys and defaults:\n{describe()}"
    run = commands.add_parser(
        "run",
        help="run the capture-and-relight loop",
        epilog=sections,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("--config", help=CONFIG_HELP)
    run.add_argument("--camera", help="probe camera URI")
    run.add_argument("--subject", help="subject depth+texture URI")
    run.add_argument(
        "--wall",
        action="append",
        help="wall output URI, repeatable: files:DIR, null:, video:FILE.mp4, http://127.0.0.1:PORT, window:",
    )
    run.add_argument("--frames", type=int, help="stop after N subject frames")
    run.add_argument("--calib", help="calib.json; default: the camera's own, if it has one")
    run.add_argument("--exposures", type=exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    run.add_argument("--summary", help="write the run summary JSON here")
    run.add_argument("--telemetry", help="write one JSON line of live stats per second here")
    run.set_defaults(handler=run_command)
    demo = commands.add_parser("demo", help="run the loop on the bundled fixture and write a contact sheet")
    demo.add_argument("--config", help=CONFIG_HELP)
    demo.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    demo.add_argument(
        "--fixture", default=str(DEMO_FIXTURE), help="fixture folder (default: the bundled one)"
    )
    demo.add_argument("--frames", type=int, help="stop after N subject frames")
    demo.set_defaults(handler=demo_command)


def run_command(args: argparse.Namespace) -> int:
    settings = load_config(args.config)
    given = {
        "camera": args.camera,
        "subject": args.subject,
        "wall": None if args.wall is None else tuple(args.wall),
        "frames": args.frames,
        "calib": args.calib,
        "exposures_s": None if args.exposures is None else tuple(args.exposures),
    }
    run = replace(settings.run, **{key: value for key, value in given.items() if value is not None})
    result = run_session(
        replace(settings, run=run), on_status=status, log=final, telemetry_path=args.telemetry
    )
    summary = result.summary()
    final(f"done: {summary['frames']} frames at {summary['fps']} fps; ms per stage {summary['stage_ms']}")
    if args.summary:
        save_json(args.summary, summary, indent=1)
    return 0


def demo_command(args: argparse.Namespace) -> int:
    fixture = Path(args.fixture)
    if not (fixture / "manifest.json").is_file():
        raise StationError(f"demo fixture {fixture} is missing; regenerate it as the README says")
    out = Path(args.out)
    uri = f"replay://{fixture}"
    settings = load_config(args.config)
    run = replace(
        settings.run,
        camera=uri,
        subject=uri,
        wall=(f"files:{out / 'frames'}",),
        frames=args.frames,
        calib=None,
        exposures_s=None,
    )
    result = run_session(replace(settings, run=run), on_status=status, log=final)
    if result.last is None:
        raise StationError(f"the fixture {fixture} has no subject frames to relight")
    last = result.last
    write_contact_sheet(out / "contact_sheet.png", last.lighting, last.normals, last.srgb8)
    summary = result.summary()
    save_json(out / "summary.json", summary, indent=1)
    final(
        f"demo: {summary['frames']} frames at {summary['fps']} fps into {out / 'frames'}; "
        f"contact sheet {out / 'contact_sheet.png'}; summary {out / 'summary.json'}"
    )
    return 0


def status(line: str) -> None:
    """The once-a-second status: rewritten in place on a terminal, one line each in a log."""
    if sys.stderr.isatty():
        print(f"\r{line}\x1b[K", end="", file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def final(line: str) -> None:
    """A line of its own (a warning, a reconnect, the closing summary), replacing a status
    line left on a terminal."""
    print("\r\x1b[K" * sys.stderr.isatty() + line, file=sys.stderr, flush=True)
