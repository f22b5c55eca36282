"""Part 3 of ``station bench sites``: the update rate one core of Site A sustains, a full update
(light, encode, publish to one subscriber process that acknowledges it) and publishing a ready
lighting alone, timed in the ``updates`` child role (:mod:`station.bench.sites.updates_role`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from station.bench.common import print_table
from station.bench.sites.launch import role_argv, start_subscriber
from station.bench.sites.plan import START_TIMEOUT_S, Plan
from station.bench.sites.processes import Processes
from station.bench.sites.shared import note

__all__ = ["update_rate"]


def update_rate(procs: Processes, plan: Plan, keys: Path, config: Path) -> None:
    """Table 3 and its note."""
    result = _run_updates(procs, plan, keys, config)
    stages = "  ".join(f"{name} {ms:.1f}" for name, ms in result["stages"].items())
    print_table(
        f"3. Site A's update rate, one process: medians of {plan.updates} full updates and "
        f"{2 * plan.updates} publishes, each of {result['bytes'] / 1e3:.0f} kB over CURVE to one "
        "subscriber process that acknowledges it before the next",
        (
            "update",
            "light ms",
            "encode ms",
            "send+ack ms",
            "total ms",
            "updates/s",
            "CPU ms",
            "updates/s/core",
        ),
        _rows(result),
    )
    note(
        f"Light: merge → unwrap → lights → specular map on a bracket already captured (stage medians "
        f"{stages}; the capture is the camera's, not the core's). Send+ack: from the hand-over to the "
        "publisher to the subscriber's acknowledgement, a round trip. CPU ms: the process's CPU time over "
        "the loop per update, every thread (OpenCL's, ZeroMQ's I/O and CURVE) included; updates/s/core "
        f"= 1000 / that. OpenCL: {result['device']}. Lost acknowledgements: {result['lost']}."
    )


def _run_updates(procs: Processes, plan: Plan, keys: Path, config: Path) -> dict[str, Any]:
    """The ``updates`` role and a subscriber that acknowledges each message: the role's result."""
    core = procs.start(
        "updates", role_argv("updates", config=str(config), keys=str(keys / "site-a"), count=plan.updates)
    )
    subscriber = None
    try:
        address = core.wait_record("address", START_TIMEOUT_S)
        subscriber = start_subscriber(
            procs, "updates-sub", address["address"], config, keys / "site-b", "header", address["ack"]
        )
        return core.wait_record("result", START_TIMEOUT_S + 30 * plan.updates)
    finally:
        core.stop()
        if subscriber is not None:
            subscriber.stop()


def _rows(result: dict[str, Any]) -> list[list[str]]:
    """The table's two rows: a full update, and a ready lighting published."""
    full, only = result["full"], result["only"]
    full_cpu = 1e3 * result["full_cpu"] / result["full_count"]
    only_cpu = 1e3 * result["only_cpu"] / result["only_count"]
    return [
        [
            "full update: light + encode + publish",
            f"{full['light']:.1f}",
            f"{full['encode']:.2f}",
            f"{full['send']:.2f}",
            f"{full['total']:.1f}",
            f"{1e3 / full['total']:.1f}",
            f"{full_cpu:.1f}",
            f"{1e3 / full_cpu:.1f}",
        ],
        [
            "publish a ready lighting: encode + publish",
            "",
            f"{only['encode']:.2f}",
            f"{only['send']:.2f}",
            f"{only['total']:.2f}",
            f"{1e3 / only['total']:.0f}",
            f"{only_cpu:.2f}",
            f"{1e3 / only_cpu:.0f}",
        ],
    ]
