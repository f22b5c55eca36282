"""OpenCL kernels: relight and normals time at 512², per path and light count, per platform.

    station bench kernels [--repeats 20]

Each OpenCL device found is measured in a process of its own (``STATION_CL_DEVICE``).
Relight: the fake subject's pixels with a normal (about 79k of 512²), lit by N median-cut
lights of the sky (N = 16, 64, 144, 512), material k_s = 0.05, n = 20, with texture, per
path: point lights for both terms, point-light diffuse with the prefiltered specular map,
SH9 diffuse with the map. Reported, one row per path and
count: the median time of one kernel call (host packing, upload, kernel, download), of the
kernel alone (OpenCL profiling events), of the float64 numpy reference in the same run, the
call's speed-up over numpy, and the kernel's arithmetic (pixels × lights × FLOPs per pair)
as a fraction of the device's FMA peak measured in the same run (``kernels/fma_probe.cl``).
Then the orthographic view model (one V) against per-pixel V, in time and error.
Normals: the kernel call per stencil. Last, the programs' build times (one per option set).
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from functools import partial

import numpy as np

from station.bench.common import on_every_device, parse_arguments, print_table, verbosity_flags
from station.core.console import ProgressBar, progress
from station.core.envmap import latlong_solid_angles
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import SpecularMap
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


@dataclass(frozen=True)
class Subject:
    """The fake subject's pixels with a normal, as the relight kernel takes them."""

    frame: SubjectFrame
    normals: np.ndarray
    views: np.ndarray
    albedo: np.ndarray

    @classmethod
    def fake(cls) -> Subject:
        frame = FakeSubject(motion=False).read()
        normals = NormalsStage(NormalsSettings("four", backend="numpy"))(frame)
        points = normals.points_m[normals.valid]
        views = -points / np.linalg.norm(points, axis=-1, keepdims=True)
        return cls(frame, normals.normals[normals.valid], views, frame.texture_rgb[normals.valid])

    def as_float64(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.normals.astype(np.float64), self.views.astype(np.float64), self.albedo.astype(np.float64)


def measure(repeats: int) -> None:
    with progress(len(PATHS) * len(COUNTS) + 2 + len(KERNEL_METHODS) + 1, "kernels") as bar:
        info = runtime().device
        bar.advance(0, "FMA peak")
        peak = measure_fma_gflops(info)
        print(f"\n{info.describe()}: FMA peak {peak:.0f} GFLOP/s", flush=True)
        env = load_environment("sky", 180)
        solid = latlong_solid_angles(360, 180)
        subject = Subject.fake()
        bar.step("relight")
        _relight(subject, env, solid, peak, repeats, bar)
        _orthographic_view(subject, env, solid, repeats, bar)
        _normals(subject.frame, repeats, bar)


def _relight(
    subject: Subject, env: np.ndarray, solid: np.ndarray, peak: float, repeats: int, bar: ProgressBar
) -> None:
    """The relight table: per path and light count, the call, the kernel alone, numpy, the
    call's speed-up and the kernel's fraction of the FMA peak."""
    material = Material(ks=0.05, shininess=20.0)
    specular = PhongPrefilter(material.shininess)(env)
    rows = []
    for name, (diffuse, path) in PATHS.items():
        kernel = OpenClPhong(material, diffuse=diffuse, specular=path, map_height=specular.radiance.shape[0])
        for count in COUNTS:
            bar.advance(0, f"relight {name}, {count} lights")
            lights = LightSet(*median_cut(env, solid, count), sh9=sh9_coefficients(env, solid))
            reference = partial(
                phong,
                *subject.as_float64(),
                lights,
                material,
                np.eye(3),
                specular_map=specular if path == "prefiltered" else None,
                diffuse=diffuse,
            )
            ms, alone = _relight_times(subject, kernel, lights, specular, repeats)
            numpy_ms = median_ms(reference, max(2, repeats // 10))
            gflops = len(subject.normals) * lights.count * FLOPS_PER_PAIR[name] / (alone * 1e6)
            speed_up, fraction = f"{numpy_ms / ms:.0f}×", f"{gflops / peak:.0%}"
            rows.append((name, count, f"{ms:.2f}", f"{alone:.2f}", f"{numpy_ms:.0f}", speed_up, fraction))
            bar.step()
    print_table(
        f"relight, {len(subject.normals)} pixels of 512², median of {repeats}",
        ("path", "lights", "call ms", "kernel ms", "numpy ms", "call vs numpy", "of FMA peak"),
        rows,
    )


def _relight_times(
    subject: Subject, kernel: OpenClPhong, lights: LightSet, specular: SpecularMap, repeats: int
) -> tuple[float, float]:
    """Median ms of the kernel call, and of the kernel alone (its profiling events)."""
    kernel_ms: list[float] = []

    def call() -> None:
        kernel(subject.normals, subject.views, subject.albedo, lights, np.eye(3), specular)
        kernel_ms.append(kernel.kernel_ms)

    return median_ms(call, repeats), statistics.median(kernel_ms)


def _normals(frame: SubjectFrame, repeats: int, bar: ProgressBar) -> None:
    """Each stencil's kernel call at 512², beside the numpy reference, then the build times."""
    depth = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)
    lens = (frame.intrinsics.fx, frame.intrinsics.fy, frame.intrinsics.cx, frame.intrinsics.cy)
    rows: list[tuple[object, ...]] = []
    for method in KERNEL_METHODS:
        bar.advance(0, f"normals {method}")
        call = NormalsKernel(runtime(), method, NormalsSettings().edge_threshold, ADAPTIVE_CURVATURE)
        ms = median_ms(partial(call, depth, lens), repeats)
        numpy_ms = median_ms(
            partial(NormalsStage(NormalsSettings(method, backend="numpy")), frame), max(2, repeats // 10)
        )
        rows.append((method, f"{ms:.2f}", f"{numpy_ms:.0f}"))
        bar.step()
    print_table("normals, 512²", ("stencil", "kernel call ms", "numpy ms"), rows)
    builds = runtime().build_ms
    rows = []
    for source in ("relight.cl", "normals.cl"):
        times = [ms for (name, _), ms in builds.items() if name == source]
        rows.append((source, len(times), f"{statistics.median(times):.0f}"))
    print_table("program builds for these scenes", ("program", "builds", "median ms"), rows)


def _orthographic_view(
    subject: Subject, env: np.ndarray, solid: np.ndarray, repeats: int, bar: ProgressBar
) -> None:
    """The one-V build against per-pixel V: time saved, and the error against the float64
    perspective render (the subject's own geometry, so how close orthographic is for it)."""
    material = Material(ks=0.05, shininess=20.0)
    lights = LightSet(*median_cut(env, solid, 144))
    truth = phong(*subject.as_float64(), lights, material, np.eye(3))
    ortho_view = np.broadcast_to(ORTHOGRAPHIC_VIEW, subject.views.shape)
    rows = []
    for per_pixel, views in ((True, subject.views), (False, ortho_view)):
        name = "perspective" if per_pixel else "orthographic"
        bar.advance(0, f"view model {name}")
        kernel = OpenClPhong(material, diffuse="lights", specular="lights", per_pixel_view=per_pixel)
        args = (subject.normals, views, subject.albedo, lights, np.eye(3))
        ms = median_ms(partial(kernel, *args), repeats)
        rows.append((name, f"{ms:.2f}", f"{nrmse(kernel(*args), truth):.2e}"))
        bar.step()
    print_table(
        "view model, points path, 144 lights",
        ("view", "call ms", "relative RMS vs perspective float64"),
        rows,
    )


def main() -> None:
    args = parse_arguments(__doc__, repeats=20, per_device=True)
    if args.here:
        measure(args.repeats)
    else:
        on_every_device(__spec__.name, ["--repeats", str(args.repeats), *verbosity_flags(args)])


if __name__ == "__main__":
    main()
