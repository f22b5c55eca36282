"""``station report`` and ``station bench``: error against run time for every knob, and the
benchmarks of :mod:`station.bench`."""

from __future__ import annotations

import argparse
import subprocess
import sys

from station.report import build_report

__all__ = ["BENCHMARKS", "register"]

BENCHMARKS = {
    "kernels": "opencl_kernels",
    "normals": "normals",
    "lights": "lights",
    "specular": "specular",
    "unwrap": "unwrap",
    "ball": "ball",
    "merge": "merge",
    "hdr_real": "hdr_real",
    "response": "response",
    "sources": "fake_sources",
    "loop": "live_loop",
    "web": "web_wall",
    "sites": "sites",
    "hull": "hull",
    "dynamics": "dynamics",
}
"""``station bench NAME`` → the module ``station.bench.<module>``."""


def register(commands: argparse._SubParsersAction) -> None:
    rep = commands.add_parser("report", help="error against run time for every approximation, as report.md")
    rep.add_argument("--out", required=True, help="folder for report.md, the CSVs and the plots")
    rep.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for CI)")
    rep.set_defaults(handler=report_command)
    ben = commands.add_parser(
        "bench", help="run one of the benchmarks (medians of repeats against a reference or a peer)"
    )
    ben.add_argument("name", choices=list(BENCHMARKS), help="which benchmark")
    ben.add_argument("--repeats", type=int, help="repeats per measurement (each benchmark has its default)")
    ben.add_argument(
        "options",
        nargs=argparse.REMAINDER,
        metavar="OPTION",
        help="what follows NAME goes to the benchmark as given: --repeats, -q, -v and its own "
        "options (station bench NAME --help lists them)",
    )
    ben.set_defaults(handler=bench_command)


def report_command(args: argparse.Namespace) -> int:
    print(f"wrote {build_report(args.out, quick=args.quick)}")
    return 0


def bench_command(args: argparse.Namespace) -> int:
    """Run ``python -m station.bench.MODULE`` with the ``--repeats``, ``-q`` and ``-v`` given
    before NAME and, after them, every word after NAME; the benchmark's parser refuses what it
    does not know (exit code 2)."""
    module = f"station.bench.{BENCHMARKS[args.name]}"
    extra = [] if args.repeats is None else ["--repeats", str(args.repeats)]
    extra += ["-q"] * (args.quiet + args.quiet_after)  # the benchmark's bar and logs follow -q and -v
    extra += ["-v"] * (args.verbose + args.verbose_after)
    return subprocess.run([sys.executable, "-m", module, *extra, *args.options], check=False).returncode
