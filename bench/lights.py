"""Light sampling: diffuse irradiance error against run time, every sampler × N.

    .venv/bin/python bench/lights.py [--repeats 5]

Maps: the 8 real probes of ``../shared/data/probes`` (when present, resized to 360×180
with area averaging) and the procedural ``sky`` (sun 1e4×) and ``panels``. Error: nRMSE
of the irradiance at 2000 random normals against the exact all-pixel float64 integral,
median over maps. Time: median over repeats and maps of one sampler call (numpy, this CPU).
The last row is SH9 irradiance (nine coefficients, no lights) on the same maps and normals.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from drivers.environments import load_environment
from station.envmap import latlong_directions, latlong_solid_angles
from station.lightset import LightSet, irradiance
from station.sh9 import sh9_coefficients, sh9_irradiance
from station.stages.lights import SAMPLERS

PROBES = Path(__file__).resolve().parents[2] / "shared" / "data" / "probes"
COUNTS = (16, 32, 64, 128, 256)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    repeats = parser.parse_args().repeats
    maps = {"sky": load_environment("sky", 180), "panels": load_environment("panels", 180)}
    for path in sorted(PROBES.glob("*.exr")):
        maps[path.stem] = cv2.resize(
            load_environment(f"file:{path}"), (360, 180), interpolation=cv2.INTER_AREA
        )
    solid = latlong_solid_angles(360, 180)
    normals = np.random.default_rng(0).normal(size=(2000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    directions = latlong_directions(360, 180).reshape(-1, 3)
    references = {}
    for name, env in maps.items():
        every = LightSet(
            directions, (env.astype(np.float64) * solid[..., None]).reshape(-1, 3), solid.reshape(-1)
        )
        references[name] = np.concatenate([irradiance(every, chunk) for chunk in np.array_split(normals, 10)])
    print(f"{len(maps)} maps ({', '.join(maps)}); nRMSE of irradiance, median over maps / ms per call")
    print(f"{'sampler':14s}" + "".join(f"{n:>18d}" for n in COUNTS))
    for sampler_name, sampler in SAMPLERS.items():
        cells = []
        for count in COUNTS:
            errors, times = [], []
            for name, env in maps.items():
                for _ in range(repeats):
                    start = time.perf_counter()
                    regions = sampler(env, solid, count)
                    times.append((time.perf_counter() - start) * 1e3)
                estimate = irradiance(LightSet(*regions), normals)
                reference = references[name]
                errors.append(np.sqrt(np.mean((estimate - reference) ** 2)) / np.sqrt(np.mean(reference**2)))
            cells.append(f"{100 * np.median(errors):7.2f}% {statistics.median(times):6.1f}ms")
        print(f"{sampler_name:14s}" + "".join(f"{c:>18s}" for c in cells))
    errors, times = [], []
    for name, env in maps.items():
        for _ in range(repeats):
            start = time.perf_counter()
            coefficients = sh9_coefficients(env, solid)
            times.append((time.perf_counter() - start) * 1e3)
        reference = references[name]
        estimate = sh9_irradiance(coefficients, normals)
        errors.append(np.sqrt(np.mean((estimate - reference) ** 2)) / np.sqrt(np.mean(reference**2)))
    print(f"{'SH9 (9 coeff.)':14s}{100 * np.median(errors):7.2f}% {statistics.median(times):6.1f}ms")


if __name__ == "__main__":
    main()
