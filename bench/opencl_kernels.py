"""OpenCL kernels: relight and normals time at 512², per path and light count, per platform.

    .venv/bin/python bench/opencl_kernels.py [--repeats 20]

Each OpenCL device found is measured in a process of its own (``STATION_CL_DEVICE``).
Relight: the fake subject's pixels with a normal (about 79k of 512²), lit by N median-cut
lights of the sky (N = 16, 64, 144, 512), material k_s = 0.05, n = 20, with texture, per
path: point lights for both terms, point-light diffuse with the prefiltered specular map,
SH9 diffuse with the map. Reported: the median time of one kernel call (host packing,
upload, kernel, download) and of the float64 numpy reference in the same run, their
ratio, and the call's arithmetic (pixels × lights × FLOPs per pair) as a fraction of the
device's measured FMA peak (``kernels/fma_probe.cl``; the probe's own peak, so an estimate).
Normals: the kernel call per stencil. Last, the programs' build times (one per option set).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

import numpy as np

from drivers.environments import load_environment
from drivers.fake_subject import FakeSubject
from kernels.device import ENV_VAR, list_devices, measure_fma_gflops
from kernels.normals import KERNEL_METHODS, NormalsKernel
from kernels.relight import RelightKernel
from kernels.runtime import runtime
from station.benchmarking import median_ms
from station.envmap import latlong_solid_angles
from station.lightset import LightSet
from station.material import Material
from station.sampling import median_cut
from station.sh9 import sh9_coefficients
from station.specular import PhongPrefilter
from station.stages.normals import ADAPTIVE_CURVATURE, DEFAULT_EDGE_THRESHOLD, NormalsStage
from station.stages.relight import phong

COUNTS = (16, 64, 144, 512)
PATHS = {
    "points": ("lights", "lights"),
    "points+map": ("lights", "prefiltered"),
    "SH9+map": ("sh9", "prefiltered"),
}
FLOPS_PER_PAIR = {"points": 22, "points+map": 12, "SH9+map": 0}
"""FLOPs per pixel and light that the light loop always does: N·L, the clamp and three FMAs
(12); point-light specular adds L·V, R·V and the test (10). Lobes skipped under 1e-7 are
not counted, nor the per-pixel map lookup and SH9 (no per-light work)."""


def measure(repeats: int) -> None:
    info = runtime().device
    peak = measure_fma_gflops(info)
    print(f"\n{info.describe()}: FMA peak {peak:.0f} GFLOP/s")
    env = load_environment("sky", 180)
    solid = latlong_solid_angles(360, 180)
    frame = FakeSubject(motion=False).read()
    normals = NormalsStage("four")(frame)
    mask = normals.valid
    n = normals.normals[mask]
    points = normals.points_m[mask]
    view = -points / np.linalg.norm(points, axis=-1, keepdims=True)
    albedo = frame.texture_rgb[mask]
    material = Material(ks=0.05, shininess=20.0)
    specular = PhongPrefilter(material.shininess)(env)
    rotation = np.eye(3)
    print(f"relight, {mask.sum()} pixels: kernel call ms / numpy ms (×faster) / fraction of peak")
    print(f"{'path':12s}" + "".join(f"{c:>30d}" for c in COUNTS))
    for name, (diffuse, path) in PATHS.items():
        kernel = RelightKernel(
            material, diffuse=diffuse, specular=path, texture=True, map_height=specular.radiance.shape[0]
        )
        cells = []
        for count in COUNTS:
            lights = LightSet(*median_cut(env, solid, count), sh9=sh9_coefficients(env, solid))
            ms = median_ms(lambda k=kernel, s=lights: k(n, view, albedo, s, rotation, specular), repeats)
            args = (
                n.astype(np.float64),
                view.astype(np.float64),
                albedo.astype(np.float64),
                lights,
                material,
                rotation,
            )
            numpy_ms = median_ms(
                lambda a=args, d=diffuse, m=specular if path == "prefiltered" else None: phong(
                    *a, specular_map=m, diffuse=d
                ),
                max(2, repeats // 10),
            )
            gflops = mask.sum() * lights.count * FLOPS_PER_PAIR[name] / (ms * 1e6)
            cells.append(f"{ms:6.2f} / {numpy_ms:6.0f} ({numpy_ms / ms:4.0f}×) / {gflops / peak:4.0%}")
        print(f"{name:12s}" + "".join(f"{c:>30s}" for c in cells))
    depth = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)
    print("normals, 512²: kernel call ms / numpy ms")
    for method in KERNEL_METHODS:
        call = NormalsKernel(method, DEFAULT_EDGE_THRESHOLD, ADAPTIVE_CURVATURE)
        ms = median_ms(lambda c=call: c(depth, frame.intrinsics), repeats)
        numpy_ms = median_ms(lambda m=method: NormalsStage(m)(frame), max(2, repeats // 10))
        print(f"  {method:10s} {ms:6.2f} / {numpy_ms:6.0f}")
    builds = runtime().build_ms
    for source in ("relight.cl", "normals.cl"):
        times = [ms for (name, _), ms in builds.items() if name == source]
        print(f"{source} built {len(times)} times for these scenes, median {statistics.median(times):.0f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--here", action="store_true", help="measure only the device this process selects")
    args = parser.parse_args()
    if args.here:
        measure(args.repeats)
        return
    for info in list_devices():
        env = {**os.environ, ENV_VAR: info.device}
        subprocess.run(
            [sys.executable, __file__, "--here", "--repeats", str(args.repeats)], env=env, check=False
        )


if __name__ == "__main__":
    main()
