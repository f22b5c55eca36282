"""The Site B runs parts 1 and 4 share: ``repeats`` runs each of Site B lit locally (``--camera``)
and remotely (a ``station publish`` Site A), taking turns, each run's summaries kept."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from station.bench.sites.launch import opencl_of, site_b_argv, start_site_a
from station.bench.sites.plan import URI, Plan
from station.bench.sites.processes import Processes

__all__ = ["site_b_runs"]


def site_b_runs(
    procs: Processes, plan: Plan, keys: Path, config: Path, bar: Any
) -> dict[str, list[dict[str, Any]]]:
    """``repeats`` runs of Site B lit locally and remotely, taking turns: each run's summaries."""
    runs: dict[str, list[dict[str, Any]]] = {"local": [], "remote": []}
    for repeat in range(plan.repeats):
        for case in runs:
            bar.advance(0, f"Site B with {case} lighting, run {repeat + 1} of {plan.repeats}")
            runs[case].append(_site_b_run(procs, case, plan.seconds, keys, config))
            bar.step()
    return runs


def _site_b_run(procs: Processes, case: str, seconds: float, keys: Path, config: Path) -> dict[str, Any]:
    """One run of ``case``: Site B's summary (``b``), Site A's (``a``, None when local) and the
    OpenCL device Site B logged."""
    folder, tag = procs.folder, f"{case}{len(procs.children):02d}"
    summary = folder / f"{tag}-b.json"
    if case == "local":
        site_b = procs.start(f"{case}-b", site_b_argv(config, ["--camera", URI], seconds, summary))
        site_b.wait_exit(seconds + 120)
        return {"b": json.loads(summary.read_text()), "a": None, "opencl": opencl_of(site_b)}
    a_summary = folder / f"{tag}-a.json"
    site_a, address = start_site_a(procs, f"{case}-a", keys / "site-a", config, summary=a_summary)
    try:
        lighting = ["--lighting", address, "--keys", str(keys / "site-b")]
        site_b = procs.start(f"{case}-b", site_b_argv(config, lighting, seconds, summary))
        site_b.wait_exit(seconds + 120)
    finally:
        site_a.stop()
    a = json.loads(a_summary.read_text()) if a_summary.is_file() else {"stage_ms": {}}
    return {"b": json.loads(summary.read_text()), "a": a, "opencl": opencl_of(site_b)}
