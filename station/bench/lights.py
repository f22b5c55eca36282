"""Light sampling: diffuse irradiance error against run time, every sampler × N, and culling.

    station bench lights [--repeats 5]

Maps: :func:`station.report.accuracy.evaluation_maps` at 360×180 (the 8 real probes when
``../shared/data`` is there, and the procedural sky and panels). Error: nRMSE of the
irradiance at 2000 random normals against the exact all-pixel float64 integral, median
over maps. Time: median over repeats and maps of one lights-stage call (numpy, this CPU;
the stage keeps its buffers between calls, as in the loop),
beside the exact all-pixel integral's time for the same 2000 normals (the reference).
Then SH9 (nine coefficients, no lights), and culling for three materials: lights kept of
128 median-cut and lat-long lights, and the irradiance error with the dropped power in
the ambient term. Last, every diffuse path on every map (the irradiance map, SH9, 128
lights of each sampler: :func:`station.report.sweeps.lighting.diffuse_paths`, the table of
``station report``'s ``real_probes`` sweep), with the default path's worst case.
"""

from __future__ import annotations

import statistics
import time
from functools import partial

import numpy as np

from station.bench.common import parse_arguments, print_table
from station.core.console import progress
from station.core.envmap import latlong_solid_angles
from station.core.lightset import LightSet, irradiance
from station.core.material import Material
from station.core.products import EnvironmentMap
from station.core.timing import median_ms
from station.lighting.culling import cull_lights
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.sampling import SAMPLERS
from station.lighting.sh9 import sh9_coefficients, sh9_irradiance
from station.report.accuracy import evaluation_maps, exact_irradiance, nrmse, unit_vectors
from station.report.sweeps.lighting import diffuse_paths

COUNTS = (16, 32, 64, 128, 256)
THRESHOLDS = (0.0, 0.001, 0.003, 0.01, 0.03)
MATERIALS = {
    "matte kd=1/π ks=0": Material(ks=0.0),
    "plastic ks=0.05 n=20": Material(ks=0.05, shininess=20),
    "glossy ks=0.5 n=200": Material(ks=0.5, shininess=200),
}


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=5).repeats
    maps = evaluation_maps(180)
    solid = latlong_solid_angles(360, 180)
    normals = unit_vectors(2000)
    with progress(len(SAMPLERS) + 4, "lights") as bar:
        bar.advance(0, "the exact references")
        start = time.perf_counter()
        references = {name: exact_irradiance(env, normals) for name, env in maps.items()}
        reference_ms = (time.perf_counter() - start) * 1e3 / len(maps)
        print(f"{len(maps)} maps ({', '.join(maps)})")
        print(f"exact all-pixel float64 reference: {reference_ms:.0f} ms per map for 2000 normals")
        bar.step()
        rows: list[tuple[str, ...]] = []
        for sampler_name in SAMPLERS:
            bar.advance(0, sampler_name)
            rows.append(
                (sampler_name, *_sampler_cells(sampler_name, maps, solid, normals, references, repeats))
            )
            bar.step()
        bar.advance(0, "SH9")
        rows.append(_sh9_row(maps, solid, normals, references, repeats))
        print_table(
            "irradiance nRMSE, median over maps, and ms per call, per light count",
            ("sampler", *(str(n) for n in COUNTS)),
            rows,
        )
        bar.step("culling")
        _culling(maps, solid, normals, references)
        bar.step("diffuse paths")
        _diffuse_paths(maps, repeats)
        bar.step()


def _sh9_row(
    maps: dict[str, np.ndarray],
    solid: np.ndarray,
    normals: np.ndarray,
    references: dict[str, np.ndarray],
    repeats: int,
) -> tuple[str, ...]:
    """SH9's irradiance nRMSE and coefficient time, median over maps, in the first count's column."""
    errors, times = [], []
    for name, env in maps.items():
        times.append(median_ms(partial(sh9_coefficients, env, solid), repeats))
        errors.append(nrmse(sh9_irradiance(sh9_coefficients(env, solid), normals), references[name]))
    cell = f"{100 * np.median(errors):.2f}% {statistics.median(times):.1f} ms"
    return ("SH9 (9 coeff.)", cell, *[""] * (len(COUNTS) - 1))


def _diffuse_paths(maps: dict[str, np.ndarray], repeats: int) -> None:
    """Every diffuse path on every map (the report's ``real_probes`` table)."""
    rows = [
        (
            row["map"],
            row["path"],
            f"{100 * row['error_diffuse']:.3f}%",
            f"{row['update_ms']:.2f}",
            f"{row['exact_ms']:.0f}",
        )
        for row in diffuse_paths(maps, repeats)
    ]
    print_table(
        "diffuse paths per map: irradiance nRMSE, ms of one lighting update (median), exact reference ms",
        ("map", "path", "nRMSE", "update ms", "exact ms"),
        rows,
    )


def _sampler_cells(
    sampler: str,
    maps: dict[str, np.ndarray],
    solid: np.ndarray,
    normals: np.ndarray,
    references: dict[str, np.ndarray],
    repeats: int,
) -> list[str]:
    """Per light count: the median over maps of the irradiance nRMSE and of the stage's ms."""
    cells = []
    for count in COUNTS:
        stage = LightsStage(LightsSettings(sampler, count))
        errors, times = [], []
        for name, env in maps.items():
            env_map = EnvironmentMap(env, np.ones(solid.shape, bool), solid, 0)
            times.append(median_ms(partial(stage, env_map), repeats))
            errors.append(nrmse(irradiance(stage(env_map), normals), references[name]))
        cells.append(f"{100 * np.median(errors):.2f}% {statistics.median(times):.1f} ms")
    return cells


def _culling(
    maps: dict[str, np.ndarray], solid: np.ndarray, normals: np.ndarray, references: dict[str, np.ndarray]
) -> None:
    """Lights kept of 128 and the irradiance nRMSE, median over maps, per sampler, material and threshold."""
    rows = []
    for method in ("median-cut", "latlong"):
        sampled = {name: LightSet(*SAMPLERS.call(method, env, solid, 128)) for name, env in maps.items()}
        for label, material in MATERIALS.items():
            cells = []
            for threshold in THRESHOLDS:
                kept, errors = [], []
                for name, lights in sampled.items():
                    culled = cull_lights(lights, material, threshold, point_specular=True)
                    kept.append(culled.count)
                    errors.append(nrmse(irradiance(culled, normals), references[name]))
                cells.append(f"{np.median(kept):.0f} {100 * np.median(errors):.2f}%")
            rows.append((method, label, *cells))
    print_table(
        "culling (point-light specular): lights kept of 128 and irradiance nRMSE, median over maps",
        ("sampler", "material", *(f"{t:.1%}" for t in THRESHOLDS)),
        rows,
    )


if __name__ == "__main__":
    main()
