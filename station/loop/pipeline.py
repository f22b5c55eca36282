"""The stages wired in one direction, with per-stage timing.

Lighting: Bracket → merge → unwrap → lights (culled for the material, with SH9 when the
diffuse path wants it) → prefiltered specular map. Subject: SubjectFrame → normals → relight.

Temporal reuse: when the new environment differs from the one the current lights and
specular map came from by less than ``reuse_threshold`` (:func:`probe_change`), those are
kept and only the HDR probe is new. The comparison is always against the map the lights
were made from, so a slow drift still adds up to a refresh.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TypeVar

import cv2
import numpy as np

from station.core.calibration import Calibration
from station.core.errors import StationError
from station.core.frames import Bracket, SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.hdr.merge import HdrImage, MergeStage
from station.lighting.culling import CULL_THRESHOLD
from station.lighting.lights import LightsStage
from station.lighting.sampling import LUMINANCE
from station.lighting.specular import PhongPrefilter, SpecularMap
from station.probe.unwrap import EnvironmentMap, UnwrapStage
from station.subject.normals import NormalMap, NormalsStage
from station.subject.relight import RelightStage, RelitFrame

__all__ = ["SPECULAR_PATHS", "Lighting", "Pipeline", "PipelineSettings", "StageTimes", "probe_change"]

T = TypeVar("T")


@dataclass(frozen=True)
class PipelineSettings:
    """The knobs of every stage; the config file's sections map onto these fields."""

    merge_weighting: str = "noise"
    merge_backend: str = "opencl"
    env_width: int = 360
    env_height: int = 180
    env_supersample: int | None = None
    """Taps per texel side in the unwrap; None picks ⌈ball diameter / map height⌉."""
    light_method: str = "median-cut"
    light_count: int = 128
    cull_threshold: float = CULL_THRESHOLD
    diffuse: str = "lights"
    specular: str = "prefiltered"
    reuse_threshold: float = 0.03
    normal_method: str = "four"
    normal_backend: str = "opencl"
    relight_backend: str = "opencl"
    view: str = "perspective"
    edge_threshold: float = 0.05
    material: Material = field(default_factory=Material)


SPECULAR_PATHS = ("prefiltered", "lights")


@dataclass(frozen=True)
class Lighting:
    """One bracket's products: the HDR probe, the environment map, the lights and, on the
    prefiltered specular path, the specular map; ``reused`` when the last ones were kept."""

    hdr: HdrImage
    env: EnvironmentMap
    lights: LightSet
    specular: SpecularMap | None = None
    reused: bool = False


def probe_change(new: EnvironmentMap, old: EnvironmentMap, block: int = 8) -> float:
    """Relative L1 change of luminous power between two maps, on blocks of ``block``² texels.

    Blocks average the camera's noise away while a sun that moves by a block still counts in
    full. Measured on the fake 10-bit camera (200² ball, 360×180 map): two brackets of a
    still scene differ by 1.5% (2.7% texel by texel), a sun twice as bright by 15%; the
    default reuse threshold, 3%, sits between.
    """
    height, width = new.solid_angle_sr.shape
    size = (width // block, height // block)

    def power(env: EnvironmentMap) -> np.ndarray:
        lum = (env.radiance.astype(np.float64) @ LUMINANCE) * env.solid_angle_sr
        return cv2.resize(lum, size, interpolation=cv2.INTER_AREA)

    a, b = power(new), power(old)
    return float(np.abs(a - b).sum() / max(b.sum(), 1e-300))


class StageTimes:
    """Wall-clock milliseconds per stage over the last ``window`` calls, for the status line and summary.

    The window keeps a long-running loop's memory flat.
    """

    def __init__(self, window: int = 600) -> None:
        self.ms: dict[str, deque[float]] = defaultdict(lambda: deque(maxlen=window))
        self._lock = threading.Lock()  # the live loop's threads time their stages here at once

    def run(self, name: str, work: Callable[[], T]) -> T:
        start = time.perf_counter()
        result = work()
        self.add(name, (time.perf_counter() - start) * 1e3)
        return result

    def add(self, name: str, ms: float) -> None:
        with self._lock:
            self.ms[name].append(ms)

    def medians(self) -> dict[str, float]:
        with self._lock:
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
        self.unwrap = UnwrapStage(
            calibration.ball, calibration.intrinsics, s.env_width, s.env_height, s.env_supersample
        )
        if s.specular not in SPECULAR_PATHS:
            raise StationError(f"specular path {s.specular!r} is not one of {', '.join(SPECULAR_PATHS)}")
        if not (np.isfinite(s.reuse_threshold) and s.reuse_threshold >= 0):
            raise StationError(f"reuse threshold {s.reuse_threshold} must be finite and not negative")
        prefiltered = s.specular == "prefiltered" and s.material.ks > 0
        self.sample_lights = LightsStage(
            s.light_method,
            s.light_count,
            sh9=s.diffuse == "sh9",
            material=s.material,
            cull_threshold=s.cull_threshold,
            point_specular=s.specular == "lights",
        )
        self.prefilter = (
            PhongPrefilter(s.material.shininess, s.env_width, s.env_height) if prefiltered else None
        )
        self.normals = NormalsStage(s.normal_method, s.edge_threshold, s.normal_backend)
        self.relight = RelightStage(s.material, diffuse=s.diffuse, backend=s.relight_backend, view=s.view)
        self.times = StageTimes()
        self._current: Lighting | None = None

    def light(self, bracket: Bracket) -> Lighting:
        hdr = self.times.run("merge", lambda: self.merge(bracket))
        env = self.times.run("unwrap", lambda: self.unwrap(hdr))
        current = self._current
        if current is not None and probe_change(env, current.env) < self.settings.reuse_threshold:
            return replace(current, hdr=hdr, reused=True)
        lights = self.times.run("lights", lambda: self.sample_lights(env))
        specular = None
        if self.prefilter is not None:
            specular = self.times.run("specular", lambda: self.prefilter(env.radiance, env.sequence))
        self._current = Lighting(hdr=hdr, env=env, lights=lights, specular=specular)
        return self._current

    def shade(self, frame: SubjectFrame, lighting: Lighting) -> tuple[NormalMap, RelitFrame]:
        normals = self.times.run("normals", lambda: self.normals(frame))
        relit = self.times.run(
            "relight", lambda: self.relight(frame, normals, lighting.lights, lighting.specular)
        )
        return normals, relit
