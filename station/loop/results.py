"""What a run of the live loop reports: counts, start-up, warm speed, latencies, stage times and
its last frame, as ``summary.json`` (:meth:`RunResult.summary`) and as lines for a person
(:meth:`RunResult.describe`).

Start-up is everything before the first relit frame: opening the camera, subject and walls,
the unwrap tables and the other stages, the first lighting and the first frame (the OpenCL
builds fall in the last two). ``fps`` counts the frames after it, over the time after it,
and the stage medians leave out each stage's first run, so a short run reports what the
loop costs once it runs and, apart, what its start cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from station.core.products import Lighting, NormalMap
from station.loop.telemetry import percentiles_ms

__all__ = ["FORMAT", "VERSION", "LastFrame", "RunResult"]

FORMAT = "station-run-summary"
VERSION = 1

STARTUP_STEPS = ("open", "tables", "stages", "first_lighting", "first_frame")
"""The parts of start-up, in the order they happen."""


@dataclass(frozen=True)
class LastFrame:
    """The final frame's products, kept for the demo's contact sheet."""

    lighting: Lighting
    normals: NormalMap
    srgb8: np.ndarray


@dataclass
class RunResult:
    """The counts of a run, kept up to date while it runs (a benchmark may poll ``frames``)."""

    frames: int = 0
    frames_skipped: int = 0
    elapsed_s: float = 0.0
    """The whole run, start-up included."""
    startup: dict[str, float] = field(default_factory=dict)
    """Seconds of each start-up step (:data:`STARTUP_STEPS`) and their ``total``."""
    warm_frames: int = 0
    """Frames relit after start-up (all but the first)."""
    warm_s: float = 0.0
    """Seconds from the first relit frame to the last."""
    cores_used: float | None = None
    """The process's CPU seconds per second over the same time: how many cores the loop kept busy."""
    latency_ms: dict[str, float | None] = field(default_factory=dict)
    stage_ms: dict[str, float] = field(default_factory=dict)
    """Median milliseconds per stage, each stage's first run left out."""
    first_ms: dict[str, float] = field(default_factory=dict)
    """Each stage's first run (start-up: OpenCL builds, first touches)."""
    lighting_updates: int = 0
    lighting_reused: int = 0
    """Of the updates, those whose probe had not changed enough to resample the lights."""
    brackets_discarded: int = 0
    camera_reconnects: int = 0
    subject_reconnects: int = 0
    """Times a lost depth camera (the subject's source) was opened again."""
    dropped: dict[str, int] = field(default_factory=dict)
    shown: dict[str, int] = field(default_factory=dict)
    warnings: int = 0
    exposure: float | None = None
    """The tone map's exposure, fixed from the first frame."""
    stopped_by: str | None = None
    """What ended the run early: ``"interrupt"`` (Ctrl-C), ``"terminate"`` (SIGTERM) or None."""
    last: LastFrame | None = None
    lighting_latencies_ms: list[float] = field(default_factory=list)
    """For each new lighting, from its bracket's capture (Site A's clock) to the first frame
    shaded with it done (this one's): the light's delay on the wall."""
    site_a: dict[str, Any] | None = None
    """Site B: what came from Site A
    (:meth:`~station.loop.sites.remote_worker.RemoteLightingWorker.report`)."""

    @property
    def interrupted(self) -> bool:
        return self.stopped_by is not None

    @property
    def fps(self) -> float:
        """Warm frames per second: the frames after the first, over the time after it."""
        return self.warm_frames / self.warm_s if self.warm_s > 0 else 0.0

    @property
    def startup_s(self) -> float | None:
        """Seconds to the first relit frame; None when there was none."""
        return self.startup.get("total")

    def summary(self) -> dict[str, Any]:
        lights = self.last.lighting.lights if self.last else None
        return {
            "format": FORMAT,
            "version": VERSION,
            "frames": self.frames,
            "startup_s": _rounded(self.startup_s),
            "startup_steps_s": {name: round(s, 3) for name, s in self.startup.items() if name != "total"},
            "warm_frames": self.warm_frames,
            "warm_s": round(self.warm_s, 3),
            "cores_used": _rounded(self.cores_used),
            "fps": round(self.fps, 2),
            "elapsed_s": round(self.elapsed_s, 3),
            "latency_ms": self.latency_ms,
            "lighting_latency_ms": {
                **percentiles_ms(self.lighting_latencies_ms),
                "count": len(self.lighting_latencies_ms),
            },
            "site_a": self.site_a,
            "lighting_updates": self.lighting_updates,
            "lighting_reused": self.lighting_reused,
            "brackets_discarded": self.brackets_discarded,
            "camera_reconnects": self.camera_reconnects,
            "subject_reconnects": self.subject_reconnects,
            "frames_skipped": self.frames_skipped,
            "dropped": self.dropped,
            "shown": self.shown,
            "stage_ms": {name: round(ms, 3) for name, ms in self.stage_ms.items()},
            "first_ms": {name: round(ms, 3) for name, ms in self.first_ms.items()},
            "lights": lights.count if lights else 0,
            "lights_sampled": lights.sampled_count if lights else 0,
            "warnings": self.warnings,
            "tonemap_exposure": self.exposure,
            "interrupted": self.interrupted,
        }

    def describe(self, outputs: dict[str, str] | None = None) -> str:
        """The run in a few aligned lines: start-up and warm speed first, then ``outputs``
        (what was written where)."""
        rows = [("start-up", self._startup_text()), ("warm", self._warm_text())]
        if self.stage_ms:
            rows.append(("stages (ms)", _stages(self.stage_ms)))
        if self.first_ms:
            rows.append(("first runs (ms)", _stages(self.first_ms)))
        lights = self.last.lighting.lights if self.last else None
        delay = percentiles_ms(self.lighting_latencies_ms)
        clocks = "" if self.site_a is None else " (Site A's clock against this one's)"
        on_wall = (
            ""
            if delay["p50"] is None or delay["p99"] is None
            else f"; on the wall {delay['p50']:.0f} ms (p99 {delay['p99']:.0f}) after capture{clocks}"
        )
        here = (  # brackets and the camera are Site A's to count when the lighting comes from there
            f"{self.lighting_updates} updates ({self.lighting_reused} reused), "
            f"{self.brackets_discarded} brackets discarded, {self.camera_reconnects} reconnects; "
            if self.site_a is None
            else f"{self.lighting_updates} updates ({self.lighting_reused} confirms); "
        )
        kept = f"{lights.count if lights else 0} of {lights.sampled_count if lights else 0} lights kept"
        rows.append(("lighting", here + kept + on_wall))
        if self.site_a is not None:
            rows.append(("Site A", _site_a(self.site_a)))
        dropped = ", ".join(f"{name} {count}" for name, count in self.dropped.items() if count) or "none"
        rows.append(("frames", f"{self.frames} relit, {self.frames_skipped} skipped; dropped: {dropped}"))
        rows.append(("warnings", f"{self.warnings}" + (f"; stopped by {self.stopped_by}" * self.interrupted)))
        rows += list((outputs or {}).items())
        width = max(len(name) for name, _ in rows)
        return "\n".join(f"{name:<{width}}  {text}" for name, text in rows)

    def _startup_text(self) -> str:
        if self.startup_s is None:
            return "not finished (no frame was relit)"
        steps = ", ".join(
            f"{name.replace('_', ' ')} {self.startup[name]:.2f}"
            for name in STARTUP_STEPS
            if name in self.startup
        )
        return f"{self.startup_s:.2f} s ({steps})"

    def _warm_text(self) -> str:
        p50, p99 = self.latency_ms.get("p50"), self.latency_ms.get("p99")
        latency = "" if p50 is None or p99 is None else f", latency p50 {p50:.0f} ms, p99 {p99:.0f} ms"
        return f"{self.fps:.1f} fps ({self.warm_frames} frames in {self.warm_s:.2f} s){latency}"


def _site_a(report: dict[str, Any]) -> str:
    rejected = ", ".join(f"{reason} {n}" for reason, n in report.get("rejected", {}).items() if n)
    return (
        f"{report.get('source')}: {report.get('applied', 0)} lightings applied, "
        f"{report.get('confirms', 0)} confirms, rejected: {rejected or 'none'}; "
        f"{report.get('connects', 0)} connects, {report.get('disconnects', 0)} disconnects"
    )


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 3)


def _stages(ms: dict[str, float]) -> str:
    return "  ".join(f"{name} {value:.1f}" for name, value in ms.items())
