"""Part 4 of ``station bench sites``: Site B's fps and frame latency with remote lighting
against local, from the runs of :mod:`station.bench.sites.site_b_runs`, and their ratio."""

from __future__ import annotations

from typing import Any

from station.bench.common import print_table
from station.bench.sites.plan import Plan
from station.bench.sites.shared import median, note

__all__ = ["site_b_table"]


def site_b_table(runs: dict[str, list[dict[str, Any]]], plan: Plan) -> None:
    """Table 4 and its note, from :func:`~station.bench.sites.site_b_runs.site_b_runs`."""
    figures = {}
    for case, summaries in runs.items():
        b = [run["b"] for run in summaries]
        figures[case] = (
            median([s["fps"] for s in b]),
            median([s["latency_ms"]["p50"] for s in b]),
            median([s["latency_ms"]["p99"] for s in b]),
            " ".join(f"{s['fps']:.1f}" for s in b),
        )
    rows = [
        [case, f"{fps:.1f}", f"{p50:.1f}", f"{p99:.1f}", each]
        for case, (fps, p50, p99, each) in figures.items()
    ]
    local, remote = figures["local"], figures["remote"]
    rows.append(
        [
            "remote / local",
            f"{remote[0] / local[0]:.2f}",
            f"{remote[1] / local[1]:.2f}",
            f"{remote[2] / local[2]:.2f}",
            "",
        ]
    )
    opencl = sorted({run["opencl"] for summaries in runs.values() for run in summaries})
    print_table(
        f"4. Site B with local (--camera) against remote (--lighting, Site A a second process) lighting: "
        f"the fixture's subject into null: for {plan.seconds:g} s, medians of {plan.repeats} runs taking "
        "turns; frame latency = subject frame read → wall done",
        ("lighting", "fps", "p50 ms", "p99 ms", "each run's fps"),
        rows,
    )
    note(
        f"Site B's OpenCL (its log): {'; '.join(opencl)}. On loopback both sites share this machine's "
        "cores: remote is Site A's process (its brackets, lights and CURVE) beside Site B's, local is the "
        "same work in one process, so the ratio is the cost of the split on one machine, not of a network."
    )
