"""OpenCL kernels: relight and normals time at 512², per path and light count, per platform.

    station bench kernels [--repeats 20]

Each OpenCL device found is measured in a process of its own (``STATION_CL_DEVICE``).
Relight: the fake subject's pixels with a normal (about 79k of 512²), lit by N median-cut
lights of the sky (N = 16, 64, 144, 512), material k_s = 0.05, n = 20, with texture, per
path: point lights for both terms, point-light diffuse with the prefiltered specular map,
SH9 diffuse with the map. Reported: the median time of one kernel call (host packing,
upload, kernel, download), of the kernel alone (OpenCL profiling events), of the float64
numpy reference in the same run, the call's speed-up over numpy, and the kernel's
arithmetic (pixels × lights × FLOPs per pair) as a fraction of the device's FMA peak
measured in the same run (``kernels/fma_probe.cl``).
Then the orthographic view model (one V) against per-pixel V, in time and error.
Normals: the kernel call per stencil. Last, the programs' build times (one per option set).
"""

from __future__ import annotations

import statistics

import numpy as np

from station.bench.common import arguments, on_every_device
from station.core.envmap import latlong_solid_angles
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.timing import median_ms
from station.drivers.environments import load_environment
from station.drivers.fake_subject import FakeSubject
from station.kernels.device import measure_fma_gflops
from station.kernels.normals import KERNEL_METHODS, NormalsKernel
from station.kernels.runtime import runtime
from station.lighting.sampling import median_cut
from station.lighting.sh9 import sh9_coefficients
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import nrmse
from station.subject.normals import ADAPTIVE_CURVATURE, NormalsSettings, NormalsStage
from station.subject.phong import ORTHOGRAPHIC_VIEW, phong
from station.subject.phong_opencl import OpenClPhong

COUNTS = (16, 64, 144, 512)
PATHS = {
    "lights": ("lights", "lights"),
    "lights+map": ("lights", "prefiltered"),
    "sh9+map": ("sh9", "prefiltered"),
}
"""Rows by (diffuse, specular) path: both from the lights; the lights and the prefiltered map;
SH9 and the map."""
FLOPS_PER_PAIR = {"lights": 29, "lights+map": 13, "sh9+map": 0}
"""FLOPs per pixel and light in the light loop (an FMA counts 2): N·L, the clamp, × k_d and
three FMAs into the colour (13); point-light specular adds L·R_v, the clamp, x^20 by square
and multiply (6), the back-face select and the FMA with k_s (16). The per-pixel work (the map
lookup, SH9, R_v) is not counted."""


def measure(repeats: int) -> None:
    info = runtime().device
    peak = measure_fma_gflops(info)
    print(f"\n{info.describe()}: FMA peak {peak:.0f} GFLOP/s")
    env = load_environment("sky", 180)
    solid = latlong_solid_angles(360, 180)
    frame = FakeSubject(motion=False).read()
    normals = NormalsStage(NormalsSettings("four", backend="numpy"))(frame)
    mask = normals.valid
    n = normals.normals[mask]
    points = normals.points_m[mask]
    view = -points / np.linalg.norm(points, axis=-1, keepdims=True)
    albedo = frame.texture_rgb[mask]
    material = Material(ks=0.05, shininess=20.0)
    specular = PhongPrefilter(material.shininess)(env)
    rotation = np.eye(3)
    print(
        f"relight, {mask.sum()} pixels: call ms, kernel alone ms / numpy ms (call ×faster) / "
        "kernel's fraction of peak"
    )
    print(f"{'path':12s}" + "".join(f"{c:>32d}" for c in COUNTS))
    for name, (diffuse, path) in PATHS.items():
        kernel = OpenClPhong(material, diffuse=diffuse, specular=path, map_height=specular.radiance.shape[0])
        cells = []
        for count in COUNTS:
            lights = LightSet(*median_cut(env, solid, count), sh9=sh9_coefficients(env, solid))
            kernel_ms: list[float] = []

            def call(k: OpenClPhong = kernel, s: LightSet = lights, times: list[float] = kernel_ms) -> None:
                k(n, view, albedo, s, rotation, specular)
                times.append(k.kernel_ms)

            ms = median_ms(call, repeats)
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
            alone = statistics.median(kernel_ms)
            gflops = mask.sum() * lights.count * FLOPS_PER_PAIR[name] / (alone * 1e6)
            cells.append(
                f"{ms:5.2f} {alone:5.2f} / {numpy_ms:5.0f} ({numpy_ms / ms:3.0f}×) / {gflops / peak:4.0%}"
            )
        print(f"{name:12s}" + "".join(f"{c:>32s}" for c in cells))
    _orthographic_view(n, view, albedo, env, solid, material, repeats)
    _normals(frame, repeats)


def _normals(frame: SubjectFrame, repeats: int) -> None:
    """Each stencil's kernel call at 512², beside the numpy reference, then the build times."""
    depth = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)
    lens = (frame.intrinsics.fx, frame.intrinsics.fy, frame.intrinsics.cx, frame.intrinsics.cy)
    print("normals, 512²: kernel call ms / numpy ms")
    for method in KERNEL_METHODS:
        call = NormalsKernel(runtime(), method, NormalsSettings().edge_threshold, ADAPTIVE_CURVATURE)
        ms = median_ms(lambda c=call: c(depth, lens), repeats)
        numpy_ms = median_ms(
            lambda m=method: NormalsStage(NormalsSettings(m, backend="numpy"))(frame), max(2, repeats // 10)
        )
        print(f"  {method:10s} {ms:6.2f} / {numpy_ms:6.0f}")
    builds = runtime().build_ms
    for source in ("relight.cl", "normals.cl"):
        times = [ms for (name, _), ms in builds.items() if name == source]
        print(f"{source} built {len(times)} times for these scenes, median {statistics.median(times):.0f} ms")


def _orthographic_view(
    n: np.ndarray,
    view: np.ndarray,
    albedo: np.ndarray,
    env: np.ndarray,
    solid: np.ndarray,
    material: Material,
    repeats: int,
) -> None:
    """The one-V build against per-pixel V: time saved, and the error against the float64
    perspective render (the subject's own geometry, so how close orthographic is for it)."""
    lights = LightSet(*median_cut(env, solid, 144))
    truth = phong(*(a.astype(np.float64) for a in (n, view, albedo)), lights, material, np.eye(3))
    ortho_view = np.broadcast_to(ORTHOGRAPHIC_VIEW, view.shape)
    print("view model, points path, 144 lights: call ms / relative RMS against perspective float64")
    for per_pixel, v in ((True, view), (False, ortho_view)):
        kernel = OpenClPhong(material, diffuse="lights", specular="lights", per_pixel_view=per_pixel)
        ms = median_ms(lambda k=kernel, vv=v: k(n, vv, albedo, lights, np.eye(3)), repeats)
        error = nrmse(kernel(n, v, albedo, lights, np.eye(3)), truth)
        print(f"  {'perspective' if per_pixel else 'orthographic':12s} {ms:6.2f} / {error:.2e}")


def main() -> None:
    args = arguments(__doc__, repeats=20, per_device=True).parse_args()
    if args.here:
        measure(args.repeats)
    else:
        on_every_device(__spec__.name, ["--repeats", str(args.repeats)])


if __name__ == "__main__":
    main()
