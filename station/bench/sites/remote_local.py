"""Part 4 of ``station bench sites``: Site B's fps and frame latency with remote lighting
against local, from the runs of :mod:`station.bench.sites.site_b_runs`, and their ratio."""

from __future__ import annotations

from typing import Any

from station.bench.common import print_table
from station.bench.sites.plan import Plan
from station.bench.sites.shared import median, note

__all__ = ["site_b_table"]


def site_b_table(configurations: dict[str, dict[str, list[dict[str, Any]]]], plan: Plan) -> None:
    """Table 4 and its note, from :func:`~station.bench.sites.site_b_runs.site_b_runs` for each
    configuration (its name → its runs)."""
    rows = []
    for name, runs in configurations.items():
        figures = {case: _figures(summaries) for case, summaries in runs.items()}
        for case, (fps, p50, p99, each) in figures.items():
            rows.append([name, case, f"{fps:.1f}", f"{p50:.1f}", f"{p99:.1f}", each])
        local, remote = figures["local"], figures["remote"]
        ratios = [f"{there / here:.2f}" for there, here in zip(remote[:3], local[:3], strict=True)]
        rows.append([name, "remote / local", *ratios, ""])
    opencl = sorted({run["opencl"] for runs in configurations.values() for s in runs.values() for run in s})
    print_table(
        f"4. Site B with local (--camera) against remote (--lighting, Site A a second process) lighting: "
        f"the fixture's subject into null: for {plan.seconds:g} s, medians of {plan.repeats} runs taking "
        "turns; frame latency = subject frame read → wall done",
        ("settings", "lighting", "fps", "p50 ms", "p99 ms", "each run's fps"),
        rows,
    )
    note(
        f"Site B's OpenCL (its log): {'; '.join(opencl)}. On loopback both sites share this machine's "
        "cores: remote is Site A's process (its brackets, lights and CURVE) beside Site B's, local is the "
        "same work in one process, so the ratio is the cost of the split on one machine, not of a network. "
        "A new lighting every 0.3 s is the latency runs' worst case; the defaults bracket once a second "
        "and confirm an unchanged lighting."
    )


def _figures(summaries: list[dict[str, Any]]) -> tuple[float, float, float, str]:
    """fps, frame latency p50 and p99 (medians over the runs) and each run's fps."""
    b = [run["b"] for run in summaries]
    return (
        median([s["fps"] for s in b]),
        median([s["latency_ms"]["p50"] for s in b]),
        median([s["latency_ms"]["p99"] for s in b]),
        " ".join(f"{s['fps']:.1f}" for s in b),
    )
