"""Phong specular: prefiltered maps against 128 point lights, error and time per exponent.

    station bench specular [--repeats 5]

Maps: :func:`station.report.accuracy.evaluation_maps` at 360×180. Error: nRMSE of the lobe
integral ∫ L max(0, r·ω)^n dΩ at 2000 random reflection vectors against the exact
all-pixel float64 sum, median over maps; for the lights, Σ P max(0, r·L)^n with 128
variance-minimisation lights. Time: median over repeats of one prefilter call (numpy,
this CPU; the lobe's spectrum is made once per exponent, timed separately), beside the
exact sum for the same 2000 vectors.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from station.bench.common import arguments
from station.core.envmap import latlong_solid_angles
from station.lighting.sampling import variance_min
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import evaluation_maps, exact_lobe, nrmse, unit_vectors

EXPONENTS = (1, 10, 50, 200, 1000)


def main() -> None:
    repeats = arguments(__doc__, repeats=5).parse_args().repeats
    maps = evaluation_maps(180)
    solid = latlong_solid_angles(360, 180)
    reflections = unit_vectors(2000, seed=1)
    lights = {name: variance_min(env, solid, 128) for name, env in maps.items()}
    print(f"{len(maps)} maps ({', '.join(maps)}); nRMSE of the Phong lobe integral, median over maps")
    print(
        f"{'n':>6s} {'map':>8s} {'prefiltered':>12s} {'128 lights':>11s} "
        f"{'setup ms':>9s} {'ms/map':>7s} {'exact ms':>9s}"
    )
    for n in EXPONENTS:
        start = time.perf_counter()
        prefilter = PhongPrefilter(n)
        setup_ms = (time.perf_counter() - start) * 1e3
        errors, point_errors, times, exact_times = [], [], [], []
        for name, env in maps.items():
            start = time.perf_counter()
            reference = exact_lobe(env, reflections, n)
            exact_times.append((time.perf_counter() - start) * 1e3)
            for _ in range(repeats):
                start = time.perf_counter()
                specular = prefilter(env)
                times.append((time.perf_counter() - start) * 1e3)
            errors.append(nrmse(specular.lobe_integral(reflections), reference))
            directions, power, _ = lights[name]
            point_errors.append(nrmse(np.maximum(reflections @ directions.T, 0.0) ** n @ power, reference))
        size = f"{2 * prefilter.height}×{prefilter.height}"
        print(
            f"{n:6d} {size:>8s} {100 * np.median(errors):11.2f}% {100 * np.median(point_errors):10.2f}% "
            f"{setup_ms:9.0f} {statistics.median(times):7.1f} {statistics.median(exact_times):9.0f}"
        )


if __name__ == "__main__":
    main()
