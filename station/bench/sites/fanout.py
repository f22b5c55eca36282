"""Part 6 of ``station bench sites``: fan-out, one publisher process sending the real lighting
over CURVE at a steady rate to 1, 4 (and 16) subscriber processes; the publisher's CPU and the
latency from its send to each subscriber's decode done."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np

from station.bench.common import print_table
from station.bench.sites.launch import role_argv, start_subscriber
from station.bench.sites.plan import START_TIMEOUT_S, Plan
from station.bench.sites.processes import Child, Processes, wait_for
from station.bench.sites.shared import note
from station.core.errors import StationError

__all__ = ["fanout"]


def _fanout_run(
    procs: Processes, plan: Plan, keys: Path, config: Path, lighting: Path, count: int
) -> list[str]:
    """One run to ``count`` subscribers, each first holding the snapshot: the table's row."""
    publisher = procs.start(
        "fanout-pub",
        role_argv(
            "publisher",
            config=str(config),
            keys=str(keys / "site-a"),
            lighting=str(lighting),
            mode="rate",
            hz=plan.fanout_hz,
            seconds=plan.fanout_seconds,
        ),
        stdin=True,
    )
    subscribers: list[Child] = []
    try:
        address = publisher.wait_record("address", START_TIMEOUT_S)["address"]
        for index in range(count):
            subscribers.append(
                start_subscriber(procs, f"fanout-sub{index}", address, config, keys / "site-b", "decode")
            )
        for subscriber in subscribers:  # each holds the snapshot (sequence 0): all connected
            subscriber.wait_record("msg", START_TIMEOUT_S)
        publisher.send("go")
        result = publisher.wait_record("result", plan.fanout_seconds + 30)
        last = result["sent"]
        with contextlib.suppress(StationError):  # one that missed it is counted below, not waited for
            wait_for(
                lambda: all(_has(s, last) for s in subscribers) or None, 5.0, None, "for the last message"
            )
    finally:
        publisher.stop()
        for subscriber in subscribers:
            subscriber.stop()
    latency_ms = [
        (m["done"] - m["sent"]) * 1e3
        for subscriber in subscribers
        for m in subscriber.records("msg")
        if m["seq"] >= 1
    ]
    p50, p99 = np.percentile(latency_ms, [50, 99]) if latency_ms else (float("nan"),) * 2
    delivered = len(latency_ms) / (result["sent"] * count)
    return [
        f"{count}",
        f"{result['sent']}",
        f"{100 * result['cpu'] / result['wall']:.1f}%",
        f"{1e3 * result['cpu'] / result['sent']:.1f}",
        f"{p50:.1f}",
        f"{p99:.1f}",
        f"{100 * delivered:.0f}%",
    ]


def _has(subscriber: Child, sequence: int) -> bool:
    """Whether ``subscriber`` wrote that it received ``sequence``."""
    return any(m["seq"] == sequence for m in subscriber.records("msg"))


def fanout(procs: Processes, plan: Plan, keys: Path, config: Path, lighting: Path, bar: Any) -> None:
    """Table 6 and its note: a run for each number of subscribers."""
    rows = []
    for count in plan.fanout:
        bar.advance(0, f"fan-out to {count} subscribers")
        rows.append(_fanout_run(procs, plan, keys, config, lighting, count))
        bar.step()
    print_table(
        f"6. Fan-out: one publisher process sends the real lighting over CURVE at {plan.fanout_hz:g}/s for "
        f"{plan.fanout_seconds:g} s to N subscriber processes, each receiving and decoding it",
        ("subscribers", "sent", "publisher CPU", "CPU ms/update", "latency p50 ms", "p99 ms", "delivered"),
        rows,
    )
    note(
        "Publisher CPU: its process's CPU time (every thread: ZeroMQ encrypts once per subscriber) over the "
        "wall time of the sending, as a share of one core. Latency: the send time in the message's header "
        "to the subscriber's decode done (time.time(), one clock), over every subscriber's messages. The "
        "subscribers are lightweight (a LightingSubscriber and decode, no shading): 16 full Site Bs cannot "
        "run on this machine's cores, so this is the publisher's side of fan-out, and the subscribers' "
        "own load sits on the same cores."
    )
