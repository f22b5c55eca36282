"""The stages wired in one direction, with per-stage timing.

Lighting: Bracket → (mains flicker divided out) → merge → unwrap → temporal filter → lights
(culled for the material, with the irradiance map or SH9 when the diffuse path wants it) →
prefiltered specular map. Every lighting update
that is not a reuse makes a new irradiance map (1.5 ms at 360×180, ``station bench lights``).
Subject: SubjectFrame → normals → relight → tone map, on the OpenCL device without a round
trip to the host when both stages run there (:mod:`station.subject.device_shading`), else one
stage after the other (:meth:`Pipeline.shade`).

Each stage's first run is timed apart (:class:`WarmStageTimes`): it holds the OpenCL build and
the first touch of every buffer, so the medians are of warm runs only. The pipeline's own
construction is timed too (:attr:`Pipeline.build_s`: the unwrap tables and the other stages).

Temporal reuse: when the new environment differs from the one the current lights and
specular map came from by less than ``reuse_threshold`` (:func:`probe_change`), those are
kept and only the HDR probe is new. The comparison is always against the map the lights
were made from, so a slow drift still adds up to a refresh.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from station.core.calibration import Calibration
from station.core.errors import StationError
from station.core.frames import Bracket, SubjectFrame
from station.core.products import EnvironmentMap, Lighting, NormalMap, RelitFrame
from station.core.timing import StageTimes
from station.hdr.flicker import FlickerReport
from station.hdr.flicker_compensation import compensate_flicker
from station.hdr.merge import MergeStage
from station.lighting.lights import LightsStage
from station.lighting.specular import PhongPrefilter
from station.lighting.temporal import TemporalFilter, block_power
from station.loop.settings import Settings
from station.probe.unwrap import UnwrapStage
from station.subject.device_shading import DeviceShading
from station.subject.normals import NormalsStage
from station.subject.relight import RelightStage
from station.subject.shaded import ShadedFrame, ShadedNow, Shading
from station.subject.tonemap import auto_exposure, tonemap_srgb8

__all__ = ["LightingStages", "Pipeline", "WarmStageTimes", "probe_change"]


def probe_change(new: EnvironmentMap, old: EnvironmentMap, block: int = 8) -> float:
    """Relative L1 change of luminous power between two maps, on blocks of ``block``² texels.

    Blocks average the camera's noise away while a sun that moves by a block still counts in
    full. Measured on the fake 10-bit camera (200² ball, 360×180 map): two brackets of a
    still scene differ by 1.5% (2.7% texel by texel), a sun twice as bright by 15%; the
    default reuse threshold, 3%, sits between.
    """
    a = block_power(new.radiance, new.solid_angle_sr, block)
    b = block_power(old.radiance, old.solid_angle_sr, block)
    return float(np.abs(a - b).sum() / max(b.sum(), 1e-300))


class WarmStageTimes(StageTimes):
    """Stage times whose medians leave out each stage's first run, kept in :attr:`first_ms`.

    The first run of a stage builds its OpenCL program (0.1–0.2 s each here) and touches its
    buffers and caches for the first time, so it is start-up, not what a frame costs; a stage
    run once (a run with one lighting update) has no warm median yet, only its first run.
    """

    def __init__(self, window: int = 600) -> None:
        super().__init__(window)
        self.first_ms: dict[str, float] = {}

    def add(self, name: str, ms: float) -> None:
        with self._lock:
            first = name not in self.first_ms
            if first:
                self.first_ms[name] = ms
        if not first:
            super().add(name, ms)

    def medians(self) -> dict[str, float]:
        """Warm medians, in the order the stages first ran (the pipeline's order)."""
        medians = super().medians()
        with self._lock:
            order = list(self.first_ms)
        return {name: medians[name] for name in order if name in medians}


class LightingStages:
    """Site A's stages for one calibration: Bracket → merge → unwrap → lights (+ maps)."""

    def __init__(self, calibration: Calibration, settings: Settings, times: WarmStageTimes) -> None:
        self.settings = s = settings
        self.times = times
        if calibration.ball is None or calibration.intrinsics is None:
            raise StationError(
                f"the calibration ({calibration.source or calibration.method}) has no mirror-ball "
                "geometry yet; add it before running the loop"
            )
        device = s.kernels.device
        start = time.perf_counter()
        self.unwrap = UnwrapStage(calibration.ball, calibration.intrinsics, s.envmap)
        tables = time.perf_counter()
        self.merge = MergeStage(calibration.response, calibration.noise, s.merge, device=device)
        self.temporal = TemporalFilter(s.temporal)
        self.sample_lights = LightsStage(
            s.lights,
            s.material,
            sh9=s.relight.diffuse == "sh9",
            point_specular=s.relight.specular == "lights",
            irradiance=s.relight.diffuse == "irradiance" and s.material.kd > 0,
        )
        prefiltered = s.relight.specular == "prefiltered" and s.material.ks > 0
        self.prefilter = (
            PhongPrefilter(s.material.shininess, s.envmap.width, s.envmap.height) if prefiltered else None
        )
        self.build_s = {"tables": tables - start, "stages": time.perf_counter() - tables}
        """Seconds spent making the unwrap tables (cached on disk) and the other stages."""
        self._current: Lighting | None = None

    def forget(self) -> None:
        """Drop the current lighting, the temporal filter's past and the lights' partition: the
        next bracket starts afresh."""
        self._current = None
        self.temporal.reset()
        self.sample_lights.coherence = None

    def light(
        self, bracket: Bracket, captured_s: float | None = None, flicker: FlickerReport | None = None
    ) -> Lighting:
        """The lighting of one bracket (``captured_s``: when it was captured, epoch seconds;
        ``flicker``: the probe's mains-flicker report, divided out of the frames first)."""
        if flicker is not None and flicker.flickering:
            response = self.merge.response
            bracket = self.times.run("flicker", lambda: compensate_flicker(bracket, response, flicker))
        hdr = self.times.run("merge", lambda: self.merge(bracket))
        unwrapped = self.times.run("unwrap", lambda: self.unwrap(hdr))
        taken_s = max(frame.timestamp_s for frame in bracket.frames)
        env = self.times.run("temporal", lambda: self.temporal(unwrapped, taken_s))
        current = self._current
        if current is not None and probe_change(env, current.env) < self.settings.lights.reuse_threshold:
            return replace(current, hdr=hdr, reused=True, captured_s=captured_s)
        lights = self.times.run("lights", lambda: self.sample_lights(env))
        specular = None
        prefilter = self.prefilter
        if prefilter is not None:
            specular = self.times.run("specular", lambda: prefilter(env.radiance, env.sequence))
        self._current = Lighting(hdr=hdr, env=env, lights=lights, specular=specular, captured_s=captured_s)
        return self._current


class Pipeline:
    """The relighting stages for one set of settings: Site A's (:attr:`lighting`, None without
    a calibration, when the lighting comes from Site A) and Site B's normals and relight."""

    def __init__(self, calibration: Calibration | None, settings: Settings | None = None) -> None:
        self.settings = s = settings or Settings()
        self.times = WarmStageTimes()
        self.lighting = None if calibration is None else LightingStages(calibration, s, self.times)
        start = time.perf_counter()
        self.normals = NormalsStage(s.normals, device=s.kernels.device)
        self.relight = RelightStage(s.material, s.relight, device=s.kernels.device)
        on_device = s.normals.backend == s.relight.backend == "opencl"
        self.device = DeviceShading(self.normals, self.relight, self.times) if on_device else None
        """The device-resident path of :meth:`submit` (None: a stage runs in numpy)."""
        lighting_s = {} if self.lighting is None else self.lighting.build_s
        self.build_s = {**lighting_s, "stages": lighting_s.get("stages", 0.0) + time.perf_counter() - start}
        """Seconds spent making the unwrap tables (cached on disk) and the other stages."""

    def light(self, bracket: Bracket, captured_s: float | None = None) -> Lighting:
        if self.lighting is None:
            raise StationError("this pipeline has no calibration: its lighting comes from Site A")
        return self.lighting.light(bracket, captured_s)

    def submit(
        self, frame: SubjectFrame, lighting: Lighting, exposure: float | None, linear: bool = False
    ) -> Shading:
        """The wall's frame of ``frame`` under ``lighting``, tone-mapped at ``exposure`` (None: from
        this frame, :func:`auto_exposure`); ``linear``: with the linear frame too. On the device
        it is still being shaded when this returns."""
        if self.device is not None:
            return self.device.submit(frame, lighting, exposure, linear)
        normals, relit = self.shade(frame, lighting)
        scale = auto_exposure(relit.linear_rgb, relit.mask) if exposure is None else exposure
        srgb8 = self.times.run("tonemap", lambda: tonemap_srgb8(relit.linear_rgb, scale))
        return ShadedNow(ShadedFrame(srgb8, relit.mask, relit.linear_rgb, scale), normals)

    def shade(self, frame: SubjectFrame, lighting: Lighting) -> tuple[NormalMap, RelitFrame]:
        normals = self.times.run("normals", lambda: self.normals(frame))
        relit = self.times.run(
            "relight", lambda: self.relight(frame, normals, lighting.lights, lighting.specular)
        )
        return normals, relit
