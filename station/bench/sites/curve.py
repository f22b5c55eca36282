"""Part 5 of ``station bench sites``: CURVE against plain TCP, a publisher and a subscriber
process passing real lightings one at a time, the CPU time per MB at each end."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from station.bench.common import print_table
from station.bench.sites.launch import role_argv, start_subscriber
from station.bench.sites.plan import MB, START_TIMEOUT_S, Plan
from station.bench.sites.processes import Processes
from station.bench.sites.shared import median, note

__all__ = ["curve_cost"]


def _lockstep(
    procs: Processes, plan: Plan, config: Path, lighting: Path, keys: Path | None
) -> dict[str, float]:
    """One run: ``messages`` lightings in lockstep, over plain TCP where ``keys`` is None and
    CURVE otherwise; the rate, the MB/s, each end's CPU ms per MB and the acknowledgements lost."""
    publisher_keys = None if keys is None else keys / "site-a"
    publisher = procs.start(
        "lockstep-pub",
        role_argv(
            "publisher",
            config=str(config),
            keys=None if publisher_keys is None else str(publisher_keys),
            lighting=str(lighting),
            mode="lockstep",
            count=plan.messages,
        ),
    )
    subscriber = None
    try:
        address = publisher.wait_record("address", START_TIMEOUT_S)
        subscriber_keys = None if keys is None else keys / "site-b"
        subscriber = start_subscriber(
            procs, "lockstep-sub", address["address"], config, subscriber_keys, "header", address["ack"]
        )
        result = publisher.wait_record("result", START_TIMEOUT_S + 5 * plan.messages)
    finally:
        publisher.stop()
        if subscriber is not None:
            subscriber.stop()
    messages = [m for m in subscriber.records("msg") if m["seq"] >= 1]
    first, last = messages[0], messages[-1]
    received_mb = (len(messages) - 1) * result["bytes"] / MB
    return {
        "rate": result["sent"] / result["wall"],
        "mb_s": result["sent"] * result["bytes"] / MB / result["wall"],
        "publisher_ms_mb": 1e3 * result["cpu"] / (result["sent"] * result["bytes"] / MB),
        "subscriber_ms_mb": 1e3 * (last["cpu"] - first["cpu"]) / received_mb,
        "lost": result["lost"],
    }


def curve_cost(procs: Processes, plan: Plan, keys: Path, config: Path, lighting: Path, bar: Any) -> None:
    """Table 5 and its note: ``repeats`` runs of each transport, taking turns."""
    runs: dict[str, list[dict[str, float]]] = {"plain TCP": [], "CURVE": []}
    for repeat in range(plan.repeats):
        for name in runs:
            bar.advance(0, f"{name}, {plan.messages} messages, run {repeat + 1}")
            runs[name].append(_lockstep(procs, plan, config, lighting, keys if name == "CURVE" else None))
    bar.step()
    figures = {
        name: {key: median([run[key] for run in each]) for key in each[0]} for name, each in runs.items()
    }
    rows = [
        [
            name,
            f"{f['rate']:.0f}",
            f"{f['mb_s']:.0f}",
            f"{f['publisher_ms_mb']:.2f}",
            f"{f['subscriber_ms_mb']:.2f}",
            f"{f['lost']:.0f}",
        ]
        for name, f in figures.items()
    ]
    plain, curve = figures["plain TCP"], figures["CURVE"]
    rows.append(
        [
            "CURVE − plain",
            "",
            "",
            f"{curve['publisher_ms_mb'] - plain['publisher_ms_mb']:+.2f}",
            f"{curve['subscriber_ms_mb'] - plain['subscriber_ms_mb']:+.2f}",
            "",
        ]
    )
    print_table(
        f"5. CURVE against plain TCP: {plan.messages} real lightings (the maps payload) from a publisher "
        "process to a subscriber process on loopback, one at a time (the next once the last was "
        f"acknowledged); medians of {plan.repeats}",
        ("transport", "msgs/s", "MB/s", "publisher CPU ms/MB", "subscriber CPU ms/MB", "lost"),
        rows,
    )
    note(
        "CPU: getrusage in each process (every thread, ZeroMQ's I/O thread where CURVE encrypts and "
        "decrypts included) over the messages, per MB passed. The subscriber reads only each header (no "
        "decode) and acknowledges it; both ends do that same Python work per message with and without "
        "keys, so the last row is CURVE's own cost. msgs/s is a one-in-flight round trip, not a stream."
    )
