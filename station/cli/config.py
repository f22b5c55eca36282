"""``station config``: a commented station.toml with every default, or a config file checked and
printed with every key filled in (:func:`station.loop.config.example`)."""

from __future__ import annotations

import argparse

from station.loop.config import example, load_config

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    con = commands.add_parser(
        "config",
        help="print a commented station.toml: every default, or a config file's settings",
        description=(
            "Print a commented station.toml for `station run --config`: every section and key "
            "at its default (--defaults), or a config file checked and filled in (--config FILE)."
        ),
    )
    what = con.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--defaults", action="store_true", help="every section and key at its default, with a comment each"
    )
    what.add_argument(
        "--config",
        metavar="FILE",
        help="check FILE and print its settings, with the keys it leaves out at their defaults",
    )
    con.set_defaults(handler=config_command)


def config_command(args: argparse.Namespace) -> int:
    print(example() if args.defaults else example(load_config(args.config), args.config), end="")
    return 0
