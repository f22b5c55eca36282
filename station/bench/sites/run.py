"""``station bench sites`` itself: its command line (:func:`main`; with the hidden ``--child
ROLE``, one of the benchmark's own processes instead) and :func:`measure`, every part in turn,
each table printed as it is done, the processes stopped at the end whatever happened."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import platform
import signal
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from station.bench.common import arguments, parse
from station.bench.sites.curve import curve_cost
from station.bench.sites.fanout import fanout
from station.bench.sites.faults import faults
from station.bench.sites.latency import latency_table
from station.bench.sites.launch import write_config
from station.bench.sites.payload import bytes_table, fixture_lighting
from station.bench.sites.plan import MODULE, Plan
from station.bench.sites.processes import Processes
from station.bench.sites.remote_local import site_b_table
from station.bench.sites.roles import ROLES, run_child
from station.bench.sites.site_b_runs import site_b_runs
from station.bench.sites.update_rate import update_rate
from station.core.console import progress
from station.core.errors import StationError
from station.loop.config import load_config
from station.loop.sites.keys import make_keys

__all__ = ["main", "measure"]


def _machine() -> str:
    """This machine in a line: its CPUs, the platform and the load average now."""
    model = platform.processor()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    cpu = model or "unknown CPU"
    return f"{os.cpu_count()} CPUs, {cpu}, {platform.platform()}; load average {_load()} at the start"


def _load() -> str:
    """The load average now: 1, 5 and 15 minutes."""
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


def measure(plan: Plan) -> None:
    """Every part, its table printed as it is done."""
    began = time.perf_counter()
    machine = _machine()
    steps = 4 * plan.repeats + 6 + len(plan.fanout)
    with (
        tempfile.TemporaryDirectory(prefix="station-bench-sites-") as name,
        Processes(Path(name)) as procs,
        progress(steps, "sites") as bar,
    ):
        folder = Path(name)
        keys = make_keys(folder / "keys")
        config = write_config(folder / "sites.toml")
        settings = load_config(config)
        runs = site_b_runs(procs, plan, keys, config, bar)
        defaults = folder / "defaults.toml"
        defaults.write_text("")  # the station as it ships: a bracket a second, unchanged ones confirmed
        default_runs = site_b_runs(procs, plan, keys, defaults, bar)
        print(f"machine: {machine}", flush=True)
        print(f"OpenCL (Site B's log): {runs['remote'][0]['opencl']}", flush=True)
        latency_table(runs, plan)
        bar.advance(0, "bytes per update")
        lighting = fixture_lighting(settings)
        bytes_table(lighting, settings)
        saved = folder / "lighting.pickle"
        saved.write_bytes(pickle.dumps(replace(lighting, hdr=None)))
        bar.step("update rate of Site A")
        update_rate(procs, plan, keys, config)
        bar.step()
        site_b_table({"a new lighting every 0.3 s": runs, "the defaults": default_runs}, plan)
        curve_cost(procs, plan, keys, config, saved, bar)
        fanout(procs, plan, keys, config, saved, bar)
        faults(procs, plan, keys, config, bar)
    print(f"\nfinished in {time.perf_counter() - began:.0f} s; load average {_load()} at the end", flush=True)


def main() -> None:
    """The benchmark, or with ``--child ROLE`` one of its processes (:mod:`station.bench.sites.roles`)."""
    usage = sys.modules[MODULE].__doc__  # the package's, imported before this module is run
    parser = arguments(usage or "", repeats=3)
    parser.set_defaults(repeats=None)
    parser.add_argument("--quick", action="store_true", help="about a minute: shorter runs, fewer of them")
    parser.add_argument(
        "--seconds", type=float, help="each Site B run of parts 1 and 4 (default 10; quick 4)"
    )
    parser.add_argument(
        "--child", choices=list(ROLES), help=argparse.SUPPRESS
    )  # the benchmark's own processes
    parser.add_argument("--child-options", default="{}", help=argparse.SUPPRESS)
    options = parse(parser)
    if options.child:
        run_child(options.child, json.loads(options.child_options))
        return
    plan = (Plan.quick if options.quick else Plan.full)(options.repeats, options.seconds)
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))  # the processes are stopped
    try:
        measure(plan)
    except StationError as error:
        print(f"station bench sites: {error}", file=sys.stderr)
        sys.exit(1)
