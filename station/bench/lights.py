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

import numpy as np

from station.bench.common import arguments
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
    repeats = arguments(__doc__, repeats=5).parse_args().repeats
    maps = evaluation_maps(180)
    solid = latlong_solid_angles(360, 180)
    normals = unit_vectors(2000)
    start = time.perf_counter()
    references = {name: exact_irradiance(env, normals) for name, env in maps.items()}
    reference_ms = (time.perf_counter() - start) * 1e3 / len(maps)
    print(f"{len(maps)} maps ({', '.join(maps)}); nRMSE of irradiance, median over maps / ms per call")
    print(f"exact all-pixel float64 reference: {reference_ms:.0f} ms per map for 2000 normals")
    print(f"{'sampler':14s}" + "".join(f"{n:>18d}" for n in COUNTS))
    for sampler_name in SAMPLERS:
        cells = []
        for count in COUNTS:
            stage = LightsStage(LightsSettings(sampler_name, count))
            errors, times = [], []
            for name, env in maps.items():
                env_map = EnvironmentMap(env, np.ones(solid.shape, bool), solid, 0)
                times.append(median_ms(lambda s=stage, e=env_map: s(e), repeats))
                errors.append(nrmse(irradiance(stage(env_map), normals), references[name]))
            cells.append(f"{100 * np.median(errors):7.2f}% {statistics.median(times):6.1f}ms")
        print(f"{sampler_name:14s}" + "".join(f"{c:>18s}" for c in cells))
    errors, times = [], []
    for name, env in maps.items():
        times.append(median_ms(lambda env=env: sh9_coefficients(env, solid), repeats))
        errors.append(nrmse(sh9_irradiance(sh9_coefficients(env, solid), normals), references[name]))
    print(f"{'SH9 (9 coeff.)':14s}{100 * np.median(errors):7.2f}% {statistics.median(times):6.1f}ms")
    print(
        "\nculling (point-light specular): lights kept of 128 and irradiance nRMSE, median over maps, "
        "per threshold"
    )
    print(f"  {'':34s}" + "".join(f"{t:>17.1%}" for t in THRESHOLDS))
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
                cells.append(f"{np.median(kept):5.0f} {100 * np.median(errors):6.2f}%")
            print(f"  {method:11s} {label:22s}" + "".join(f"{c:>17s}" for c in cells))
    print("\ndiffuse paths per map: irradiance nRMSE, ms of one lighting update (median), exact reference ms")
    for row in diffuse_paths(maps, repeats):
        print(
            f"  {row['map']:10s} {row['path']:26s} {100 * row['error_diffuse']:7.3f}% "
            f"{row['update_ms']:7.2f} ms {row['exact_ms']:7.0f} ms"
        )


if __name__ == "__main__":
    main()
