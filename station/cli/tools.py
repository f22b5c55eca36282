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
    ben.set_defaults(handler=bench_command)


def report_command(args: argparse.Namespace) -> int:
    print(f"wrote {build_report(args.out, quick=args.quick)}")
    return 0


def bench_command(args: argparse.Namespace) -> int:
    module = f"station.bench.{BENCHMARKS[args.name]}"
    extra = [] if args.repeats is None else ["--repeats", str(args.repeats)]
    extra += ["-q"] * (args.quiet + args.quiet_after)  # the benchmark's bar and logs follow -q
    return subprocess.run([sys.executable, "-m", module, *extra], check=False).returncode
