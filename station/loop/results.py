"""What a run of the live loop reports: counts, latencies, stage times and its last frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from station.core.products import Lighting, NormalMap

__all__ = ["LastFrame", "RunResult"]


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
    latency_ms: dict[str, float | None] = field(default_factory=dict)
    stage_ms: dict[str, float] = field(default_factory=dict)
    lighting_updates: int = 0
    lighting_reused: int = 0
    """Of the updates, those whose probe had not changed enough to resample the lights."""
    brackets_discarded: int = 0
    camera_reconnects: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    shown: dict[str, int] = field(default_factory=dict)
    warnings: int = 0
    exposure: float | None = None
    """The tone map's exposure, fixed from the first frame."""
    interrupted: bool = False
    last: LastFrame | None = None

    @property
    def fps(self) -> float:
        return self.frames / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def summary(self) -> dict[str, Any]:
        lights = self.last.lighting.lights if self.last else None
        return {
            "frames": self.frames,
            "fps": round(self.fps, 2),
            "elapsed_s": round(self.elapsed_s, 3),
            "latency_ms": self.latency_ms,
            "lighting_updates": self.lighting_updates,
            "lighting_reused": self.lighting_reused,
            "brackets_discarded": self.brackets_discarded,
            "camera_reconnects": self.camera_reconnects,
            "frames_skipped": self.frames_skipped,
            "dropped": self.dropped,
            "shown": self.shown,
            "stage_ms": {name: round(ms, 3) for name, ms in self.stage_ms.items()},
            "lights": lights.count if lights else 0,
            "lights_sampled": lights.sampled_count if lights else 0,
            "warnings": self.warnings,
            "tonemap_exposure": self.exposure,
            "interrupted": self.interrupted,
        }
