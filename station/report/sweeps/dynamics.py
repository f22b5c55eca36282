"""A Site A that moves: the wall's error against its latency, for the settings a site chooses."""

from __future__ import annotations

import math

from station.report.dynamics.cases import SCENES, Case, comparison, measure, sweeps
from station.report.scene import Scene
from station.report.sweeps.common import Budget, Plot, RelightTiming, Rows, sweep

__all__ = ["dynamics_sweep"]

KEYS = ("latency_p50_ms", "latency_p99_ms", "missed", "updates", "update_ms")


@sweep("dynamics", "A lamp stepping at Site A: error while moving against latency", Plot(
    "latency_p50_ms", "error_moving", label="settings"
))  # fmt: skip
def dynamics_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """The fake camera's lamp toggles every second (4 exposures at 30 fps, the lighting thread
    simulated on the camera's clock with the real stages, ``station bench dynamics``); the
    wall (60 fps) against the all-texel float64 render of the true environment at each
    frame's time. latency: from each step to the first wall frame within 10% of the new
    state (p50, p99; missed: steps never reached before the next); error_moving: the wall's
    nRMSE against the truth at every frame, averaged. ``before`` is a burst per bracket once a
    second with no temporal filter, fresh lights and no deghosting; ``after`` is the defaults
    with the exposure cycle, and the other rows change the settings they name. A p50 that is
    a step never reached is drawn at the step period."""
    cases: list[Case] = comparison(["step"])
    cases += [case for case in sweeps({"step"}, budget.quick) if case.scene.name == "step"]
    shorten = 0.5 if budget.quick else 1.0
    for case in cases:
        row = measure(case, seconds=SCENES["step"].seconds * shorten)
        period_ms = 1e3 * float(SCENES["step"].options["step_period_s"])
        latency = row.get("latency_p50_ms", math.inf)
        yield {
            "settings": case.label,
            **{key: row.get(key) for key in KEYS},
            "error_moving": row.get("moving_nrmse"),
            "latency_p50_ms": latency if math.isfinite(latency) else period_ms,
        }
