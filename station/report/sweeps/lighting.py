"""Sweeps of the lighting's knobs: samplers × N, the specular path, the diffuse paths (SH9,
the irradiance map, point lights), culling, and the diffuse paths on the real probes."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import numpy as np

from station.core import checkout
from station.core.envmap import latlong_solid_angles, sample_latlong
from station.core.lightset import irradiance
from station.core.material import Material
from station.core.products import EnvironmentMap
from station.core.timing import median_ms
from station.lighting.culling import cull_lights
from station.lighting.irradiance import IrradiancePrefilter
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.sampling import SAMPLERS
from station.lighting.sh9 import sh9_coefficients, sh9_irradiance
from station.lighting.specular import PhongPrefilter
from station.probe.unwrap import EnvmapSettings
from station.report.accuracy import evaluation_maps, exact_irradiance, nrmse, unit_vectors
from station.report.scene import Scene
from station.report.sweeps.common import (
    PLASTIC,
    Budget,
    NotMeasuredError,
    Plot,
    RelightTiming,
    Rows,
    absent,
    errors,
    sweep,
)
from station.subject.relight import RelightSettings

DEFAULT_DIFFUSE = RelightSettings().diffuse

__all__ = [
    "culling_sweep",
    "diffuse_paths",
    "lights_sweep",
    "real_probes_sweep",
    "sh9_sweep",
    "specular_sweep",
]


@sweep(
    "lights",
    "Lights: sampler × N",
    plot=Plot(
        "relight_ms",
        "error_total",
        "sampler",
        "count",
        ordered=True,
        default=(("sampler", LightsSettings().method), ("count", LightsSettings().count)),
    ),
)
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
    plot=Plot("relight_ms", "error_specular", "path", "n", ordered=True),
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


@sweep(
    "sh9",
    "Diffuse: the irradiance map and SH9 against point lights",
    plot=Plot(
        "relight_ms",
        "error_diffuse",
        "diffuse",
        "path",
        ordered=True,
        default=(("diffuse", DEFAULT_DIFFUSE),),
    ),
)
def sh9_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Diffuse-term nRMSE (matte, k_s = 0) against the all-texel render; ms: relighting 512²
    (OpenCL kernel call)."""
    matte = Material(ks=0.0)
    for count in budget.counts:
        stage = LightsStage(LightsSettings("median-cut", count), sh9=True, irradiance=True)
        lights = stage(scene.env)
        yield {
            "diffuse": "lights",
            "path": f"{count} lights",
            **errors(scene, lights, matte),
            "relight_ms": timing.relight_ms(lights, matte),
        }
    for path, label in (("sh9", "SH9"), ("irradiance", "irradiance map")):
        yield {
            "diffuse": path,
            "path": label,
            **errors(scene, lights, matte, diffuse=path),
            "relight_ms": timing.relight_ms(lights, matte, diffuse=path),
        }


@sweep(
    "culling",
    "Culling threshold",
    plot=Plot(
        "relight_ms",
        "error_total",
        "material",
        "threshold",
        ordered=True,
        default=(("threshold", LightsSettings().cull_threshold),),
    ),
)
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


DIFFUSE_COUNT = 128
"""The light count of the point-light diffuse paths in :func:`diffuse_paths`, the loop's."""


def _diffuse_estimators(
    height: int,
) -> dict[str, Callable[[EnvironmentMap], Callable[[np.ndarray], np.ndarray]]]:
    """Diffuse path → (map → what one lighting update makes, as E at unit normals)."""
    irradiance_map = IrradiancePrefilter(2 * height, height)

    def by_lights(sampler: str) -> Callable[[EnvironmentMap], Callable[[np.ndarray], np.ndarray]]:
        stage = LightsStage(LightsSettings(sampler, DIFFUSE_COUNT))
        return lambda env: partial(irradiance, stage(env))

    paths = {
        "irradiance map": lambda env: partial(sample_latlong, irradiance_map(env.radiance)),
        "SH9": lambda env: partial(sh9_irradiance, sh9_coefficients(env.radiance, env.solid_angle_sr)),
    }
    return paths | {f"{DIFFUSE_COUNT} {sampler}": by_lights(sampler) for sampler in SAMPLERS}


def diffuse_paths(maps: dict[str, np.ndarray], repeats: int, normals: int = 2000) -> Rows:
    """Per map and diffuse path: the irradiance nRMSE at random normals against the all-texel
    float64 integral, and the ms of one lighting update's work for that path (median of
    repeats, numpy on this CPU) beside the all-texel reference's for the same normals; then
    the default path's worst case over the maps: its largest error, on the map named, with
    the median over maps of its update time (one map's median can catch a burst of another
    job on a shared machine; the rows above show each)."""
    directions = unit_vectors(normals)
    default = f"{DEFAULT_DIFFUSE} map" if DEFAULT_DIFFUSE == "irradiance" else DEFAULT_DIFFUSE
    defaults: list[dict] = []
    for name, radiance in maps.items():
        height = radiance.shape[0]
        solid = latlong_solid_angles(2 * height, height)
        env = EnvironmentMap(radiance, np.ones(solid.shape, bool), solid, 0)
        start = time.perf_counter()
        reference = exact_irradiance(radiance, directions)
        exact_ms = (time.perf_counter() - start) * 1e3  # the reference, timed in the same run
        for path, update in _diffuse_estimators(height).items():
            row = {
                "map": name,
                "path": path,
                "error_diffuse": nrmse(update(env)(directions), reference),
                "update_ms": median_ms(partial(update, env), repeats),
                "exact_ms": exact_ms,
            }
            defaults += [row] if path == default else []
            yield row
    worst = max(defaults, key=lambda row: row["error_diffuse"])
    typical = float(np.median([row["update_ms"] for row in defaults]))
    yield {**worst, "map": f"worst ({worst['map']})", "path": f"{default} (default)", "update_ms": typical}


@sweep("real_probes", "Diffuse paths on the 8 real probes of ../shared/data/probes and the fakes", plot=None)
def real_probes_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Irradiance nRMSE of each diffuse path (the irradiance map, SH9, 128 lights of each sampler) at
    2000 random normals against the all-texel float64 integral, on each CC0 probe and the fake sky
    and panels (area-averaged to the loop's 360×180), and the ms of one lighting update's work
    for the path (numpy, median of repeats); the last row is the default path's worst error, with
    its update time's median over the maps.
    Skipped in the quick report; the fakes alone where the data is absent."""
    if budget.quick:
        raise NotMeasuredError("The quick report leaves it out (it integrates 8 real probes exactly).")
    probes = checkout.SHARED_DATA / "probes"
    yield from diffuse_paths(evaluation_maps(EnvmapSettings().height, probes), budget.repeats)
    if not probes.is_dir():
        raise NotMeasuredError("The real probes' rows: " + absent("the 8 CC0 probes", probes))
