"""Part 1 of ``station bench sites``: the lighting latency, Site A's capture to the first Site B
frame shaded with that lighting done, split into Site A's part and the rest, remote beside the
one-process loop (from the runs of :mod:`station.bench.sites.site_b_runs`)."""

from __future__ import annotations

from typing import Any

from station.bench.common import print_table
from station.bench.sites.plan import LIGHTING_INTERVAL_S, Plan
from station.bench.sites.shared import median, note

__all__ = ["SITE_A_STAGES", "latency_table"]

SITE_A_STAGES = ("merge", "unwrap", "lights", "specular")


def latency_table(runs: dict[str, list[dict[str, Any]]], plan: Plan) -> None:
    """Table 1 and its note, from :func:`~station.bench.sites.site_b_runs.site_b_runs`."""
    rows = []
    frame_ms = []
    for case, label in (("remote", "remote: Site A → Site B"), ("local", "local: one process")):
        figures = runs[case]
        latency = [run["b"]["lighting_latency_ms"] for run in figures]
        stages = [run["a"]["stage_ms"] if run["a"] else run["b"]["stage_ms"] for run in figures]
        site_a = median([sum(s.get(name, 0.0) for name in SITE_A_STAGES) for s in stages])
        p50 = median([entry["p50"] for entry in latency])
        frame_ms.append(1e3 / median([run["b"]["fps"] for run in figures]))
        rows.append(
            [
                label,
                f"{median([entry['count'] for entry in latency]):.0f}",
                f"{p50:.0f}",
                f"{median([entry['p99'] for entry in latency]):.0f}",
                f"{site_a:.1f}",
                *(f"{median([s.get(name) for s in stages]):.1f}" for name in SITE_A_STAGES),
                f"{p50 - site_a:.0f}",
            ]
        )
    print_table(
        f"1. Lighting latency: Site A's capture → the first Site B frame shaded with it done, ms; a new "
        f"lighting from every bracket ({LIGHTING_INTERVAL_S:g} s apart at least); medians of {plan.repeats} "
        f"runs of {plan.seconds:g} s",
        ("lighting", "updates", "p50", "p99", "Site A part", *SITE_A_STAGES, "rest of p50"),
        rows,
    )
    note(
        "Updates: lightings Site B shaded with in a run. Site A part: the sum of Site A's stage medians from "
        "capture done to lights and specular map made (its summary's stage_ms; local: the same stages in "
        "Site B's process). Rest of p50: p50 minus that: encoding (table 2), publishing through CURVE, "
        "receiving and checking at Site B (remote), then the wait for Site B's next subject frame to start "
        f"and that frame's shading (a frame every {frame_ms[0]:.0f} ms remote, {frame_ms[1]:.0f} ms local). "
        "The lighting Site B starts with is not a sample (its first frame is start-up: the OpenCL builds); "
        "with a few dozen samples a run, p99 is close to its slowest one."
    )
