"""Part 7's second fault: a network stall between the sites, through a
:class:`~station.bench.sites.proxy.HoldingProxy` that holds what it is sent; which lighting
Site B applies after the release, what the heartbeats closed, and whether the wall kept relighting."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from station.bench.sites.fault_checks import stale_check, wall_check, warm_records
from station.bench.sites.launch import site_b_argv, start_site_a, start_subscriber
from station.bench.sites.plan import MB, START_TIMEOUT_S, Plan
from station.bench.sites.processes import Processes, wait_for
from station.bench.sites.proxy import HoldingProxy
from station.core.errors import StationError

__all__ = ["stall_fault"]


@dataclass(frozen=True)
class _Stall:
    """What one stall showed."""

    held_at: float
    released_at: float
    applied: list[dict[str, Any]]
    """Each lighting Site B's lighting thread applied (through the proxy)."""
    seen: list[dict[str, Any]]
    """Each message an observer straight to Site A received: Site A's newest at any time."""
    superseded: int
    """Backlog messages Site B's lighting thread skipped in the whole run (-1: not reported)."""
    records: list[dict[str, Any]]
    """Site B's telemetry past its start-up."""
    closed: list[dict[str, Any]]
    """The proxy's connections closed during the stall (:attr:`HoldingProxy.events`)."""

    def newest(self, at: float) -> int:
        """Site A's newest sequence at ``at``."""
        return max((m["seq"] for m in self.seen if m["done"] <= at), default=-1)


def stall_fault(procs: Processes, plan: Plan, keys: Path, config: Path) -> tuple[list[list[str]], str]:
    """Stall the network between the sites (a :class:`HoldingProxy` that holds what it is sent)."""
    stall = _stall(procs, plan, keys, config)
    happened = _connections(stall)
    return _rows(plan, stall, happened), _note(plan, stall, happened)


def _stall(procs: Processes, plan: Plan, keys: Path, config: Path) -> _Stall:
    """Site A, an observer straight to it, and through the proxy a Site B and a Site B lighting
    thread in a process of its own; the proxy held for ``stall_s`` once all are warm."""
    folder = procs.folder
    telemetry = folder / "stall-telemetry.jsonl"
    site_a, address = start_site_a(procs, "stall-a", keys / "site-a", config)
    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    with HoldingProxy((host, int(port))) as proxy:
        observer = start_subscriber(procs, "stall-observer", address, config, keys / "site-b", "decode")
        worker = start_subscriber(procs, "stall-worker", proxy.address, config, keys / "site-b", "worker")
        lighting = ["--lighting", proxy.address, "--keys", str(keys / "site-b")]
        site_b = procs.start(
            "stall-b", site_b_argv(config, lighting, 600, folder / "stall-b.json", telemetry)
        )
        wait_for(lambda: len(warm_records(telemetry)) >= 2 or None, START_TIMEOUT_S, site_b, "warm")
        wait_for(lambda: len(worker.records("applied")) >= 2 or None, START_TIMEOUT_S, worker, "applying")
        time.sleep(1.5)
        held_at = time.time()
        proxy.hold()
        time.sleep(plan.stall_s)
        released_at = time.time()
        proxy.release()
        time.sleep(4.0)
        site_b.stop()
        worker.stop()
        observer.stop()
        site_a.stop()
        events = list(proxy.events)
    counts = worker.records("counts")
    return _Stall(
        held_at=held_at,
        released_at=released_at,
        applied=worker.records("applied"),
        seen=observer.records("msg"),
        superseded=counts[-1]["superseded"] if counts else -1,
        records=warm_records(telemetry),
        closed=[e for e in events if held_at <= e["time"] <= released_at],
    )


def _connections(stall: _Stall) -> str:
    """What became of the proxy's connections during the stall, in words."""
    closed = stall.closed
    if not closed:
        return "no connection closed during the stall"
    by = sorted({e["closed_by"] for e in closed})
    sides = {"client": "Site B's side", "upstream": "Site A's side"}
    held_at = stall.held_at
    span = f"{min(e['time'] for e in closed) - held_at:.1f}–{max(e['time'] for e in closed) - held_at:.1f} s"
    return (
        f"{len(closed)} connections closed during the stall, {span} into it, by "
        f"{' and '.join(sides[side] for side in by)}, dropping "
        f"{sum(e['dropped'] for e in closed) / MB:.1f} MB the proxy held"
    )


def _rows(plan: Plan, stall: _Stall, happened: str) -> list[list[str]]:
    """The stall's rows of table 7."""
    released_at, newest = stall.released_at, stall.newest
    before = [a for a in stall.applied if a["time"] < stall.held_at]
    after = [a for a in stall.applied if a["time"] >= released_at]
    if not after:
        raise StationError("Site B applied no lighting after the stall")
    first = after[0]
    within = [a for a in after if a["time"] < released_at + 1.0]
    label = f"network stall {plan.stall_s:g} s (holding proxy)"
    return [
        [
            label,
            "first lighting Site B applied after",
            f"sequence {first['seq']}, {first['time'] - released_at:.2f} s after the release; Site A's "
            f"newest then {newest(first['time'])} (at the release {newest(released_at)}; the last before "
            f"the stall {before[-1]['seq'] if before else -1})",
        ],
        [
            "",
            "applied in the first second after",
            f"{len(within)}, of which {sum(a['seq'] >= newest(a['time']) for a in within)} Site A's newest "
            f"when applied; backlog messages skipped (superseded) in the whole run: {stall.superseded}",
        ],
        ["", "the connections", happened],
        ["", "wall kept relighting", wall_check(stall.records)],
        ["", "stale shown", stale_check(stall.records, stall.held_at)],
    ]


def _note(plan: Plan, stall: _Stall, happened: str) -> str:
    """The note under table 7: what the stall did."""
    if stall.closed:
        what = (
            "the heartbeat timeout closed the connection, and with it the backlog the proxy held. Site B "
            "redialled at once; the proxy held the new connection's handshake until the release, then Site B "
            "subscribed again and Site A answered with its last-value snapshot, the newest lighting, not a "
            "backlog"
        )
    else:
        what = (
            "what the proxy held arrived at the release, and Site B's lighting thread skipped the backlog "
            "to its newest message (superseded)"
        )
    return (
        f"The stall: heartbeats every {plan.heartbeat_s:g} s, a peer silent for "
        f"{plan.heartbeat_timeout_s:g} s is dropped. {happened[0].upper() + happened[1:]}: {what}. Site B's "
        "lighting thread (a RemoteLightingWorker in a process of its own, through the same proxy) timed each "
        "lighting applied; an observer straight to Site A gave Site A's newest."
    )
