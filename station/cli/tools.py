"""``station report`` and ``station bench``: error against run time for every knob, and the
source checkout's benchmarks."""

from __future__ import annotations

import argparse
import subprocess
import sys

from station.core.checkout import BENCH
from station.core.errors import StationError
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
}
"""``station bench NAME`` → ``bench/<file>.py`` in the source checkout."""


def register(commands: argparse._SubParsersAction) -> None:
    rep = commands.add_parser("report", help="error against run time for every approximation, as report.md")
    rep.add_argument("--out", required=True, help="folder for report.md, the CSVs and the plots")
    rep.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for CI)")
    rep.set_defaults(handler=report_command)
    ben = commands.add_parser("bench", help="run a benchmark of the source checkout's bench/ folder")
    ben.add_argument("name", choices=list(BENCHMARKS), help="which benchmark")
    ben.add_argument("--repeats", type=int, help="repeats per measurement (each benchmark has its default)")
    ben.set_defaults(handler=bench_command)


def report_command(args: argparse.Namespace) -> int:
    print(f"wrote {build_report(args.out, quick=args.quick)}")
    return 0


def bench_command(args: argparse.Namespace) -> int:
    script = BENCH / f"{BENCHMARKS[args.name]}.py"
    if not script.is_file():
        raise StationError(
            f"benchmarks live in the source checkout's bench/ folder, and {script} is not there"
        )
    extra = [] if args.repeats is None else ["--repeats", str(args.repeats)]
    return subprocess.run([sys.executable, str(script), *extra], check=False).returncode
