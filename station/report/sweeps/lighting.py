"""Sweeps of the lighting's knobs: samplers × N, the specular path, SH9, culling, and the
samplers on the real probes."""

from __future__ import annotations

from functools import partial

import cv2

from station.core.material import Material
from station.core.timing import median_ms
from station.drivers.environments import load_environment
from station.lighting.culling import cull_lights
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.sampling import SAMPLERS
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import PROBES
from station.report.scene import Scene
from station.report.sweeps.common import PLASTIC, Budget, RelightTiming, Rows, errors, sweep

__all__ = ["culling_sweep", "lights_sweep", "real_probes_sweep", "sh9_sweep", "specular_sweep"]


@sweep("lights", "Lights: sampler × N", plot=("relight_ms", "error_total", "sampler"))
def lights_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Relit-image nRMSE (diffuse, specular, total) of N point lights for both terms,
    k_s = 0.05, n = 20, against the all-texel render; ms: sampling the map (numpy) and
    relighting 512² with them (OpenCL kernel call)."""
    for sampler in SAMPLERS:
        for count in budget.counts:
            stage = LightsStage(LightsSettings(sampler, count))
            sample_ms = median_ms(partial(stage, scene.env), budget.repeats)
            lights = stage(scene.env)
            yield {
                "sampler": sampler,
                "count": lights.count,
                **errors(scene, lights, PLASTIC),
                "sample_ms": sample_ms,
                "relight_ms": timing.relight_ms(lights, PLASTIC),
            }


@sweep(
    "specular",
    "Specular path: 128 point lights (lights) against the prefiltered map",
    plot=("relight_ms", "error_specular", "path"),
)
def specular_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Specular-term nRMSE (k_s = 0.5) against the all-texel render; ms: building the map (once per
    probe) and relighting 512² (diffuse from the same 128 median-cut lights)."""
    lights = LightsStage(LightsSettings("median-cut", 128))(scene.env)
    height, width = scene.env.solid_angle_sr.shape
    for shininess in (10.0, 50.0, 200.0):
        material = Material(ks=0.5, shininess=shininess)
        prefilter = PhongPrefilter(shininess, width, height)
        build_ms = median_ms(partial(prefilter, scene.env.radiance, scene.env.sequence + 1), budget.repeats)
        specular_map = prefilter(scene.env.radiance, scene.env.sequence)
        for path, extra in (("lights", {}), ("prefiltered", {"specular_map": specular_map})):
            yield {
                "n": shininess,
                "path": path,
                **errors(scene, lights, material, **extra),
                "build_ms": build_ms if path == "prefiltered" else 0.0,
                "relight_ms": timing.relight_ms(
                    lights, material, path, specular_map=extra.get("specular_map")
                ),
            }


@sweep("sh9", "Diffuse: SH9 against point lights", plot=("relight_ms", "error_diffuse", "path"))
def sh9_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Diffuse-term nRMSE (matte, k_s = 0) against the all-texel render; ms: relighting 512²."""
    matte = Material(ks=0.0)
    for count in budget.counts:
        stage = LightsStage(LightsSettings("median-cut", count), sh9=True)
        lights = stage(scene.env)
        yield {
            "path": f"{count} lights",
            **errors(scene, lights, matte),
            "relight_ms": timing.relight_ms(lights, matte),
        }
    yield {
        "path": "SH9",
        **errors(scene, lights, matte, diffuse="sh9"),
        "relight_ms": timing.relight_ms(lights, matte, diffuse="sh9"),
    }


@sweep("culling", "Culling threshold", plot=("relight_ms", "error_total", "material"))
def culling_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """128 median-cut lights for both terms (k_s = 0.05, n = 20), culled at each threshold with the
    dropped power folded into the ambient term: lights kept, total nRMSE, and the 512² relight time
    saved against no culling."""
    sampled = LightsStage(LightsSettings("median-cut", 128))(scene.env)
    base = timing.relight_ms(sampled, PLASTIC)
    for threshold in (0.0, 0.001, 0.003, 0.01, 0.03):
        kept = cull_lights(sampled, PLASTIC, threshold, point_specular=True)
        ms = timing.relight_ms(kept, PLASTIC)
        yield {
            "material": "plastic",
            "threshold": threshold,
            "kept": kept.count,
            **errors(scene, kept, PLASTIC),
            "relight_ms": ms,
            "saved_ms": base - ms,
        }


@sweep("real_probes", "Lights on the real probes of ../shared/data/probes", plot=None)
def real_probes_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Each CC0 probe (area-averaged to the scene's map size) lights the fake subject; relit-image
    nRMSE of 128 lights per sampler against that probe's all-texel render, and the sampling time.
    Skipped in the quick report and where the data is absent."""
    probes = sorted(PROBES.glob("*.exr")) if PROBES.is_dir() and not budget.quick else []
    height = scene.env.solid_angle_sr.shape[0]
    for path in probes:
        radiance = cv2.resize(
            load_environment(f"file:{path}"), (2 * height, height), interpolation=cv2.INTER_AREA
        )
        probe = Scene.fake(radiance, scene.frame.intrinsics.width)
        for sampler in SAMPLERS:
            stage = LightsStage(LightsSettings(sampler, 128))
            lights = stage(probe.env)
            yield {
                "probe": path.stem,
                "sampler": sampler,
                **errors(probe, lights, PLASTIC),
                "sample_ms": median_ms(partial(stage, probe.env), max(1, budget.repeats // 3)),
            }
