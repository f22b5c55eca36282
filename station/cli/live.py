"""``station run`` and ``station demo``: the live loop from options and a config file, and the
loop on the bundled fixture with a contact sheet.

Both end with the run's summary on stdout (start-up and the warm speed first,
:meth:`~station.loop.results.RunResult.describe`); the status line and logs go to stderr.
Ctrl-C ends a run cleanly, outputs finalised, with exit code 130; SIGTERM the same with 0.

The demo loops the fixture for ``--seconds`` past start-up: its first pass is recorded to
``frames/`` (the files wall takes only those frames, ``[run] record_frames``) while the loop
goes on into ``null:``, so its fps is the warm loop's, as ``station run`` on the looped
fixture into ``null:`` measures it, not the files wall's writing speed.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from station.cli.arguments import CONFIG_HELP, exposures
from station.core.checkout import DEMO_FIXTURE
from station.core.console import StatusLine
from station.core.errors import EXIT_INTERRUPTED, StationError
from station.core.formats import save_json
from station.drivers.fixture import Fixture
from station.loop.config import describe, load_config
from station.loop.results import RunResult
from station.loop.session import run_session
from station.loop.settings import Settings
from station.loop.sites.two_sites import site_a_process
from station.walls import WALLS
from station.walls.contact_sheet import write_contact_sheet

__all__ = ["DEMO_SECONDS", "register"]

DEMO_SECONDS = 3.0
"""The demo's warm seconds: ~100 frames here, enough for a steady fps, short enough for CI."""

WALL_SPELLINGS = {
    "files": "files:DIR",
    "null": "null:",
    "video": "video:FILE.mp4",
    "http": "http://127.0.0.1:PORT",
    "window": "window:",
    "faces": "faces:DIR",
}
"""How each wall kind's URI is written, for ``--help``; a kind missing here still shows."""


def wall_kinds() -> str:
    """Every wall kind :data:`station.walls.WALLS` knows, as its URI is written."""
    return ", ".join(WALL_SPELLINGS.get(kind, f"{kind}:…") for kind in WALLS)


def register(commands: argparse._SubParsersAction) -> None:
    sections = f"config file sections, keys and defaults:\n{describe()}"
    run = commands.add_parser(
        "run",
        help="run the capture-and-relight loop",
        epilog=sections,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("--config", help=CONFIG_HELP)
    run.add_argument("--camera", help="probe camera URI (both sites on this machine)")
    run.add_argument(
        "--lighting",
        help="Site B: Site A's tcp://HOST:5556 (station publish), or a recorded replay://DIR?stream=lighting",
    )
    run.add_argument(
        "--keys", help="this Site B's key folder from station keys (for --lighting off this machine)"
    )
    run.add_argument("--subject", help="subject depth+texture URI")
    run.add_argument("--wall", action="append", help=f"wall output URI, repeatable: {wall_kinds()}")
    run.add_argument("--frames", type=int, help="stop after N subject frames")
    run.add_argument("--seconds", type=float, help="stop after S seconds past start-up")
    run.add_argument("--calib", help="calib.json; default: the camera's own, if it has one")
    run.add_argument("--exposures", type=exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    run.add_argument("--summary", help="write the run summary JSON here")
    run.add_argument("--telemetry", help="write one JSON line of live stats per second here")
    run.set_defaults(handler=run_command)
    demo = commands.add_parser(
        "demo",
        help="run the loop on the bundled fixture and write a contact sheet",
        description="Relight the fixture: its first pass to OUT/frames, then looped into null: for "
        "a warm fps; writes OUT/summary.json and OUT/contact_sheet.png.",
    )
    demo.add_argument("--config", help=CONFIG_HELP)
    demo.add_argument("--out", default="out/demo", help="output folder")
    demo.add_argument(
        "--fixture", default=str(DEMO_FIXTURE), help="fixture folder (default: the bundled one)"
    )
    demo.add_argument(
        "--seconds", type=float, default=DEMO_SECONDS, help="seconds to loop the fixture past start-up"
    )
    demo.add_argument("--frames", type=int, help="stop after N subject frames")
    demo.add_argument(
        "--two-sites",
        action="store_true",
        help="Site A (station publish) and Site B as two processes on loopback, with throwaway keys",
    )
    demo.set_defaults(handler=demo_command)


def run_command(args: argparse.Namespace) -> int:
    settings = load_config(args.config)
    given = {
        "camera": args.camera,
        "lighting": args.lighting,
        "subject": args.subject,
        "wall": None if args.wall is None else tuple(args.wall),
        "frames": args.frames,
        "seconds": args.seconds,
        "calib": args.calib,
        "exposures_s": None if args.exposures is None else tuple(args.exposures),
    }
    run = replace(settings.run, **{key: value for key, value in given.items() if value is not None})
    sites = settings.sites if args.keys is None else replace(settings.sites, keys=args.keys)
    result = _run(replace(settings, run=run, sites=sites), args.telemetry)
    outputs = {}
    if args.summary:
        save_json(args.summary, result.summary(), indent=1)
        outputs["summary"] = args.summary
    if args.telemetry:
        outputs["telemetry"] = args.telemetry
    print(result.describe(outputs))
    return _exit_code(result)


def demo_command(args: argparse.Namespace) -> int:
    fixture = Path(args.fixture)
    if not (fixture / "manifest.json").is_file():
        raise StationError(f"demo fixture {fixture} is missing; regenerate it as the README says")
    recording = Fixture(fixture)
    first_pass = len(recording.timestamps(recording.pick_stream("subject", None)))
    uri = f"replay://{fixture}?loop=1"
    settings = load_config(args.config)
    if args.two_sites:
        options = ["--config", args.config] if args.config else []
        with site_a_process(uri, options) as site_a:
            sites = replace(settings.sites, keys=str(site_a.site_b_keys))
            return _demo(args, replace(settings, sites=sites), uri, first_pass, lighting=site_a.address)
    return _demo(args, settings, uri, first_pass)


def _demo(
    args: argparse.Namespace, settings: Settings, uri: str, first_pass: int, lighting: str | None = None
) -> int:
    """The demo's run: the fixture's camera (or Site A's ``lighting``) and subject, its first
    pass to OUT/frames, then the contact sheet and the summary."""
    fixture, out = Path(args.fixture), Path(args.out)
    frames = out / "frames"
    run = replace(
        settings.run,
        camera=None if lighting else uri,
        lighting=lighting,
        subject=uri,
        wall=(f"files:{frames}", "null:"),
        frames=args.frames,
        seconds=args.seconds,
        record_frames=first_pass,
        calib=None,
        exposures_s=None,
    )
    result = _run(replace(settings, run=run))
    last = result.last
    if last is None:
        if result.interrupted:
            return _exit_code(result)
        raise StationError(f"the fixture {fixture} has no subject frames to relight")
    write_contact_sheet(out / "contact_sheet.png", last.lighting, last.normals, last.srgb8)
    save_json(out / "summary.json", result.summary(), indent=1)
    recorded = result.shown.get(f"files:{frames}", 0)
    outputs = {
        "wrote": f"{frames} ({recorded} frames: the fixture's first pass)",
        "contact sheet": str(out / "contact_sheet.png"),
        "summary": str(out / "summary.json"),
    }
    print(result.describe(outputs))
    return _exit_code(result)


def _exit_code(result: RunResult) -> int:
    return EXIT_INTERRUPTED if result.stopped_by == "interrupt" else 0


def _run(settings: Settings, telemetry: str | None = None) -> RunResult:
    """The session with the status line on stderr and each wall's address on stdout."""
    with StatusLine() as status:
        return run_session(settings, on_status=status.show, on_url=print, telemetry_path=telemetry)
