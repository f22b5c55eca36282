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

from station.bench.common import parse_arguments, print_table
from station.core.console import progress
from station.core.envmap import latlong_solid_angles
from station.lighting.sampling import variance_min
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import evaluation_maps, exact_lobe, nrmse, unit_vectors

EXPONENTS = (1, 10, 50, 200, 1000)


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=5).repeats
    maps = evaluation_maps(180)
    solid = latlong_solid_angles(360, 180)
    reflections = unit_vectors(2000, seed=1)
    lights = {name: variance_min(env, solid, 128) for name, env in maps.items()}
    print(f"{len(maps)} maps ({', '.join(maps)})")
    rows = []
    with progress(len(EXPONENTS), "specular") as bar:
        for n in EXPONENTS:
            bar.advance(0, f"n = {n}")
            rows.append(_exponent_row(n, maps, lights, reflections, repeats))
            bar.step()
    print_table(
        "nRMSE of the Phong lobe integral, median over maps",
        ("n", "map", "prefiltered", "128 lights", "setup ms", "ms/map", "exact ms"),
        rows,
    )


def _exponent_row(
    n: int,
    maps: dict[str, np.ndarray],
    lights: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    reflections: np.ndarray,
    repeats: int,
) -> tuple[object, ...]:
    """One exponent: the map's size, both errors, the lobe's setup, the prefilter's and the exact sum's ms."""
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
        lobes = np.maximum(reflections @ directions.T, 0.0) ** n @ power
        point_errors.append(nrmse(lobes, reference))
    return (
        n,
        f"{2 * prefilter.height}×{prefilter.height}",
        f"{100 * np.median(errors):.2f}%",
        f"{100 * np.median(point_errors):.2f}%",
        f"{setup_ms:.0f}",
        f"{statistics.median(times):.1f}",
        f"{statistics.median(exact_times):.0f}",
    )


if __name__ == "__main__":
    main()
