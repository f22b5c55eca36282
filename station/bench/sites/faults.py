"""Part 7 of ``station bench sites``: faults, a real Site A (``station publish``) and a real Site B
(``station run --lighting``) under :mod:`~station.bench.sites.kill_fault`,
:mod:`~station.bench.sites.stall_fault` (with short heartbeats) and
:mod:`~station.bench.sites.key_faults`, in one table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from station.bench.common import print_table
from station.bench.sites.key_faults import key_faults
from station.bench.sites.kill_fault import kill_fault
from station.bench.sites.launch import write_config
from station.bench.sites.plan import Plan
from station.bench.sites.processes import Processes
from station.bench.sites.shared import note
from station.bench.sites.stall_fault import stall_fault

__all__ = ["faults"]


def faults(procs: Processes, plan: Plan, keys: Path, config: Path, bar: Any) -> None:
    """Table 7 and the stall's note: each fault in turn, a step of the bar each."""
    bar.advance(0, "fault: Site A killed and restarted")
    rows = kill_fault(procs, plan, keys, config)
    bar.step("fault: a network stall")
    stall_config = write_config(
        procs.folder / "stall.toml",
        heartbeat_s=plan.heartbeat_s,
        heartbeat_timeout_s=plan.heartbeat_timeout_s,
    )
    stall_rows, stall_note = stall_fault(procs, plan, keys, stall_config)
    bar.step("fault: wrong keys")
    rows += stall_rows + key_faults(procs, keys, config)
    bar.step()
    print_table(
        "7. Faults: a real Site A (station publish) and a real Site B (station run --lighting, --telemetry)",
        ("fault", "check", "result"),
        rows,
    )
    note(stall_note)
