"""The stages wired in one direction, with per-stage timing.

Lighting: Bracket → merge → unwrap → lights. Subject: SubjectFrame → normals → relight.
The pipeline holds no frame state; the loop decides when lighting is refreshed.
"""

from __future__ import annotations

import time
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from station.calibration import Calibration
from station.errors import StationError
from station.frames import Bracket, SubjectFrame
from station.lightset import LightSet
from station.material import Material
from station.stages.lights import LightsStage
from station.stages.merge import HdrImage, MergeStage
from station.stages.normals import NormalMap, NormalsStage
from station.stages.relight import RelightStage, RelitFrame
from station.stages.unwrap import EnvironmentMap, UnwrapStage

__all__ = ["Lighting", "Pipeline", "PipelineSettings", "StageTimes"]

T = TypeVar("T")


@dataclass(frozen=True)
class PipelineSettings:
    """The knobs of every stage; the config file's sections map onto these fields."""

    merge_weighting: str = "noise"
    merge_backend: str = "opencl"
    env_width: int = 360
    env_height: int = 180
    light_method: str = "latlong"
    light_count: int = 144
    normal_method: str = "central4"
    edge_threshold: float = 0.05
    material: Material = field(default_factory=Material)


@dataclass(frozen=True)
class Lighting:
    """One bracket's products: the HDR probe, the environment map and the lights."""

    hdr: HdrImage
    env: EnvironmentMap
    lights: LightSet


class StageTimes:
    """Wall-clock milliseconds per stage over the last ``window`` calls, for the status line and summary.

    The window keeps a long-running loop's memory flat.
    """

    def __init__(self, window: int = 600) -> None:
        self.ms: dict[str, deque[float]] = defaultdict(lambda: deque(maxlen=window))

    def run(self, name: str, work: Callable[[], T]) -> T:
        start = time.perf_counter()
        result = work()
        self.ms[name].append((time.perf_counter() - start) * 1e3)
        return result

    def medians(self) -> dict[str, float]:
        return {name: float(np.median(values)) for name, values in self.ms.items()}


class Pipeline:
    """The relighting stages for one calibration and one set of settings."""

    def __init__(self, calibration: Calibration, settings: PipelineSettings | None = None) -> None:
        self.settings = settings or PipelineSettings()
        s = self.settings
        if calibration.ball is None or calibration.intrinsics is None:
            raise StationError(
                f"the calibration ({calibration.source or calibration.method}) has no mirror-ball "
                "geometry yet; add it before running the loop"
            )
        self.merge = MergeStage(calibration.response, calibration.noise, s.merge_weighting, s.merge_backend)
        self.unwrap = UnwrapStage(calibration.ball, calibration.intrinsics, s.env_width, s.env_height)
        self.sample_lights = LightsStage(s.light_method, s.light_count)
        self.normals = NormalsStage(s.normal_method, s.edge_threshold)
        self.relight = RelightStage(s.material)
        self.times = StageTimes()

    def light(self, bracket: Bracket) -> Lighting:
        hdr = self.times.run("merge", lambda: self.merge(bracket))
        env = self.times.run("unwrap", lambda: self.unwrap(hdr))
        lights = self.times.run("lights", lambda: self.sample_lights(env))
        return Lighting(hdr=hdr, env=env, lights=lights)

    def shade(self, frame: SubjectFrame, lighting: Lighting) -> tuple[NormalMap, RelitFrame]:
        normals = self.times.run("normals", lambda: self.normals(frame))
        relit = self.times.run("relight", lambda: self.relight(frame, normals, lighting.lights))
        return normals, relit
