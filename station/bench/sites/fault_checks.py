"""How part 7 judges a fault from Site B's telemetry: whether its wall kept relighting (fps > 0
in every record after start-up) and whether it showed its lighting stale."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from station.bench.sites.shared import read_telemetry

__all__ = ["stale_check", "wall_check", "warm_records"]


def warm_records(path: Path) -> list[dict[str, Any]]:
    """The telemetry records of a Site B past its start-up."""
    return [r for r in read_telemetry(path) if r.get("warm")]


def wall_check(records: list[dict[str, Any]]) -> str:
    """Whether the wall showed frames in every record (fps > 0), with the count and the lowest."""
    fps = [r["fps"] for r in records]
    if not fps:
        return "no: no telemetry record after start-up"
    blank = sum(f <= 0 for f in fps)
    verdict = "yes" if not blank else "no"
    return f"{verdict}: fps > 0 in {len(fps) - blank} of {len(fps)} records (min {min(fps):.1f})"


def stale_check(records: list[dict[str, Any]], since: float) -> str:
    """Whether records were marked ``lighting_stale``, and how long after ``since`` the first."""
    stale = [r for r in records if r.get("lighting_stale")]
    if not stale:
        return "no record marked lighting_stale"
    return (
        f"yes: {len(stale)} records stale, the first {stale[0]['time'] - since:.1f} s after the fault began"
    )
