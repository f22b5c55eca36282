"""Part 7's first fault: Site A killed (SIGKILL) under a running Site B and restarted on the same
port after ``down_s``; whether Site B's wall kept relighting, showed its lighting stale, and how
long it took to apply the new session's first lighting."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from station.bench.sites.fault_checks import stale_check, wall_check, warm_records
from station.bench.sites.launch import site_b_argv, start_site_a, start_subscriber
from station.bench.sites.plan import START_TIMEOUT_S, Plan
from station.bench.sites.processes import Processes, wait_for
from station.bench.sites.shared import read_telemetry

__all__ = ["kill_fault"]


@dataclass(frozen=True)
class _Restart:
    """What one kill and restart showed."""

    killed_at: float
    restarted_at: float
    listening_s: float
    """From the new Site A's start to its listening."""
    startup_s: float
    """The new Site A's summary's start-up."""
    back: dict[str, Any]
    """Site B's first telemetry record not stale again, of the new session."""
    applied: dict[str, Any]
    """The first lighting of the new session Site B's lighting thread applied."""
    records: list[dict[str, Any]]


def kill_fault(procs: Processes, plan: Plan, keys: Path, config: Path) -> list[list[str]]:
    """Kill Site A under a running Site B, restart it after ``down_s``, and see Site B recover."""
    run = _kill_and_restart(procs, plan, keys, config)
    applied, back, restarted_at = run.applied, run.back, run.restarted_at
    label = f"kill Site A (SIGKILL), restart after {plan.down_s:g} s"
    return [
        [label, "wall kept relighting", wall_check(run.records)],
        ["", "stale shown", stale_check(run.records, run.killed_at)],
        [
            "",
            "recovery after the restart",
            f"{applied['time'] - restarted_at:.2f} s to the first lighting of the new session applied "
            f"(Site B's lighting thread); telemetry: stale false again {back['time'] - restarted_at:.1f} s "
            "after (records once a second)",
        ],
        [
            "",
            "of which Site A",
            f"{run.listening_s:.2f} s from its start to listening (Python, imports, camera, tables; its "
            f"summary's start-up {run.startup_s:.2f} s), its first bracket captured "
            f"{applied['captured'] - restarted_at:.2f} s after the restart; the rest: its lighting, Site "
            "B's redial (0.1 s doubling to 1 s while Site A is away) and the trip",
        ],
    ]


def _kill_and_restart(procs: Processes, plan: Plan, keys: Path, config: Path) -> _Restart:
    """Site A, a Site B and a Site B lighting thread in a process of its own; Site A killed once both are
    warm, restarted on its port after ``down_s``, and every process stopped once Site B is back."""
    folder = procs.folder
    telemetry = folder / "kill-telemetry.jsonl"
    site_a, address = start_site_a(procs, "kill-a", keys / "site-a", config)
    port = address.rsplit(":", 1)[1]
    lighting = ["--lighting", address, "--keys", str(keys / "site-b")]
    site_b = procs.start("kill-b", site_b_argv(config, lighting, 600, folder / "kill-b.json", telemetry))
    worker = start_subscriber(procs, "kill-worker", address, config, keys / "site-b", "worker")
    wait_for(lambda: len(warm_records(telemetry)) >= 2 or None, START_TIMEOUT_S, site_b, "warm")
    worker.wait_record("applied", START_TIMEOUT_S)
    time.sleep(2.0)
    old = warm_records(telemetry)[-1]["site_a"]["session"]
    killed_at = time.time()
    site_a.kill()
    time.sleep(plan.down_s)
    restarted_at = time.time()
    summary = folder / "kill-a2.json"
    site_a2, _ = start_site_a(
        procs, "kill-a2", keys / "site-a", config, bind=f"tcp://127.0.0.1:{port}", summary=summary
    )
    listening_s = time.time() - restarted_at

    def recovered(record: dict[str, Any]) -> bool:
        session = (record.get("site_a") or {}).get("session")
        return record["time"] > restarted_at and not record["lighting_stale"] and session not in (None, old)

    back = wait_for(
        lambda: next((r for r in read_telemetry(telemetry) if recovered(r)), None), 30.0, site_b, "recovered"
    )
    applied = worker.wait_record("applied", 30.0, lambda r: r["session"] != old and r["time"] > restarted_at)
    time.sleep(2.0)
    site_b.stop()
    worker.stop()
    site_a2.stop()
    startup = json.loads(summary.read_text())["startup_s"] if summary.is_file() else float("nan")
    records = warm_records(telemetry)
    return _Restart(killed_at, restarted_at, listening_s, startup, back, applied, records)
