"""The capture-and-relight loop: brackets refresh the lighting, subject frames are relit and shown.

This is the spine's sequential loop: each iteration optionally captures a bracket
(every ``lighting_every`` subject frames) and then relights one subject frame with the
latest good lighting. A camera stream that ends keeps its last lighting; a subject
stream that ends stops the loop, as does ``frames`` or Ctrl-C. Once a second
``on_status`` gets a one-line summary: fps and the milliseconds per stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from drivers.camera import Camera, DepthSource
from station.errors import EndOfStream, StationError
from station.frames import SubjectFrame
from station.pipeline import Lighting, Pipeline
from station.stages.normals import NormalMap
from station.stages.relight import RelitFrame
from station.tonemap import auto_exposure, tonemap_srgb8
from station.wall import Wall

__all__ = ["LastFrame", "RunResult", "run_loop"]


@dataclass(frozen=True)
class LastFrame:
    """The final frame's products, kept for the demo's contact sheet."""

    lighting: Lighting
    subject: SubjectFrame
    normals: NormalMap
    relit: RelitFrame
    srgb8: np.ndarray


@dataclass
class RunResult:
    frames: int = 0
    lighting_updates: int = 0
    lighting_reused: int = 0
    """Of the updates, those whose probe had not changed enough to resample the lights."""
    elapsed_s: float = 0.0
    stage_ms: dict[str, float] = field(default_factory=dict)
    exposure: float | None = None
    interrupted: bool = False
    last: LastFrame | None = None

    @property
    def fps(self) -> float:
        return self.frames / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def summary(self) -> dict:
        return {
            "frames": self.frames,
            "fps": round(self.fps, 2),
            "elapsed_s": round(self.elapsed_s, 3),
            "lighting_updates": self.lighting_updates,
            "stage_ms": {name: round(ms, 3) for name, ms in self.stage_ms.items()},
            "lights": self.last.lighting.lights.count if self.last else 0,
            "lights_sampled": (self.last.lighting.lights.sampled or self.last.lighting.lights.count)
            if self.last
            else 0,
            "lighting_reused": self.lighting_reused,
            "tonemap_exposure": self.exposure,
            "interrupted": self.interrupted,
        }


def status_line(result: RunResult, stage_ms: dict[str, float]) -> str:
    stages = " ".join(f"{name} {ms:.1f}" for name, ms in stage_ms.items())
    return f"{result.frames} frames, {result.fps:.1f} fps | ms: {stages}"


def run_loop(
    camera: Camera,
    subject: DepthSource,
    walls: Sequence[Wall],
    pipeline: Pipeline,
    *,
    frames: int | None = None,
    exposures_s: Sequence[float] | None = None,
    lighting_every: int = 1,
    on_status: Callable[[str], None] | None = None,
) -> RunResult:
    """Run until ``frames`` subject frames are shown, the subject ends, or Ctrl-C."""
    result = RunResult()
    times = pipeline.times
    lighting: Lighting | None = None
    camera_open = True
    start = last_status = time.perf_counter()
    try:
        while frames is None or result.frames < frames:
            if camera_open and result.frames % lighting_every == 0:
                try:
                    bracket = times.run("capture", lambda: camera.capture_bracket(exposures_s))
                    lighting = pipeline.light(bracket)
                    result.lighting_updates += 1
                    result.lighting_reused += lighting.reused
                except EndOfStream:
                    camera_open = False
            if lighting is None:
                raise StationError(
                    f"{camera.source_id} gave no bracket, so there is no lighting to relight with"
                )
            try:
                frame = times.run("subject", subject.read)
            except EndOfStream:
                break
            normals, relit = pipeline.shade(frame, lighting)
            if result.exposure is None:
                result.exposure = auto_exposure(relit.linear_rgb, relit.mask)
            srgb8 = tonemap_srgb8(relit.linear_rgb, result.exposure)
            times.run("wall", lambda: [wall.show(relit, srgb8) for wall in walls])  # noqa: B023
            result.frames += 1
            result.last = LastFrame(lighting, frame, normals, relit, srgb8)
            now = time.perf_counter()
            result.elapsed_s = now - start
            if on_status is not None and now - last_status >= 1.0:
                on_status(status_line(result, times.medians()))
                last_status = now
    except KeyboardInterrupt:
        result.interrupted = True
    result.elapsed_s = time.perf_counter() - start
    result.stage_ms = times.medians()
    return result
