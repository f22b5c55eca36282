"""``station publish`` and ``station keys``: Site A's half of the loop, and the CURVE keys that
let the two sites talk over a network.

Site A (``publish``) films the ball and publishes each lighting over ZeroMQ; each Site B
(``station run --lighting tcp://HOST:PORT``) relights its user with the newest one. Without
``--keys`` both stay on loopback; ``station keys --out DIR`` makes one folder per site, and
each site takes its own with ``--keys``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from station.cli.arguments import CONFIG_HELP, exposures
from station.core.console import StatusLine
from station.core.errors import EXIT_INTERRUPTED, StationError
from station.core.formats import save_json
from station.core.lighting_message import PAYLOADS
from station.loop.config import load_config
from station.loop.sites.keys import add_subscriber, make_keys
from station.loop.sites.publish_session import publish_session

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    pub = commands.add_parser(
        "publish",
        help="Site A: film the mirror ball and publish each lighting to the Site Bs",
        description="Capture, check, merge, unwrap and sample lights as `station run` does, and "
        "publish each new lighting over ZeroMQ; Site B runs `station run --lighting tcp://HOST:PORT`.",
    )
    pub.add_argument("--config", help=CONFIG_HELP)
    pub.add_argument("--camera", help="probe camera URI")
    pub.add_argument(
        "--bind", help="where to publish, e.g. tcp://*:5556 (needs --keys; default: [sites] bind, loopback)"
    )
    pub.add_argument("--keys", help="Site A's key folder from station keys (DIR/site-a)")
    pub.add_argument("--calib", help="calib.json; default: the camera's own, if it has one")
    pub.add_argument("--exposures", type=exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    pub.add_argument(
        "--interval", type=float, help="shortest seconds between brackets ([run] lighting_interval_s)"
    )
    pub.add_argument("--payload", choices=PAYLOADS, help="what each message carries ([sites] payload)")
    pub.add_argument("--seconds", type=float, help="stop after S seconds")
    pub.add_argument("--summary", help="write what was published as JSON here")
    pub.set_defaults(handler=publish_command)
    keys = commands.add_parser(
        "keys",
        help="make the CURVE key pairs for Site A and its Site Bs",
        description="Write DIR/site-a (for station publish --keys) and one DIR/NAME per Site B (for "
        "station run --lighting ... --keys); copy each folder to its site. Secrets are owner-only.",
    )
    keys.add_argument("--out", required=True, help="new folder for the keys (never overwritten)")
    keys.add_argument(
        "--site-b", action="append", metavar="NAME", help="a Site B's name, repeatable (default: site-b)"
    )
    keys.add_argument("--add", metavar="NAME", help="add one Site B to the existing keys in --out")
    keys.set_defaults(handler=keys_command)


def publish_command(args: argparse.Namespace) -> int:
    settings = load_config(args.config)
    run = settings.run
    given = {
        "camera": args.camera,
        "calib": args.calib,
        "seconds": args.seconds,
        "lighting_interval_s": args.interval,
        "exposures_s": None if args.exposures is None else tuple(args.exposures),
    }
    run = replace(run, **{key: value for key, value in given.items() if value is not None})
    sites = {"bind": args.bind, "keys": args.keys, "payload": args.payload}
    site = replace(settings.sites, **{key: value for key, value in sites.items() if value is not None})
    with StatusLine() as status:
        result = publish_session(
            replace(settings, run=run, sites=site),
            on_status=status.show,
            on_address=lambda address: print(f"publishing on {address}", flush=True),
        )
    if args.summary:
        save_json(args.summary, result.summary(), indent=1)
    print(result.describe())
    return EXIT_INTERRUPTED if result.run.stopped_by == "interrupt" else 0


def keys_command(args: argparse.Namespace) -> int:
    if args.add:
        if args.site_b:
            raise StationError("--add names one new Site B; leave out --site-b")
        folder = add_subscriber(args.out, args.add)
        print(
            f"added {args.add}: copy {folder} to that Site B, and {args.out}/site-a/subscribers/"
            f"{args.add}.key into Site A's site-a/subscribers/ if Site A runs from another copy "
            "(it reads the allow list at every new connection: no restart)"
        )
        return 0
    names = tuple(args.site_b or ("site-b",))
    out = make_keys(args.out, names)
    print(f"copy {out / 'site-a'} to Site A: station publish --keys {out / 'site-a'} --bind tcp://*:5556")
    for name in names:
        print(
            f"copy {out / name} to {name}: station run --lighting tcp://SITE_A_HOST:5556 --keys {out / name}"
        )
    return 0
