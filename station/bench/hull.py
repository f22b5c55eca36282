"""Visual hull: depth, normals and shading error against the fake rig's truth, and time per frame.

    station bench hull [--repeats 5] [--quick]

The fake rig (:class:`~station.drivers.fake_rig.FakeRig`) films the fake body with N = 4, 8 and
16 cameras; the virtual camera is 512² (256² with ``--quick``). Three cases, each the hull's
depth on the selected OpenCL device:

- ``true silhouettes``: the rig's exact silhouettes, so what is left is the hull's own excess,
  the space between the body and the intersection of N cones (the hull is larger than the body
  by construction: it cannot see concavities, and with few views its front bulges);
- ``plate``: silhouettes by background subtraction from the images (the site's case);
- ``noise``, ``camouflage``, ``calibration`` and ``all three``: the same with sensor noise
  (σ = 2 codes), a background partly of the subject's colours, calibration error (each camera
  turned 0.2° and moved 2 mm), one at a time and together; and the camouflage again with
  silhouettes that take nothing darker than the plate for a shadow (``shadow_ratio`` 1.0, the
  trade-off the silhouettes' docstring measures).

Errors: the worst view's silhouette IoU against the truth; over the true silhouette of the
virtual view, the depth error |hull − body| in mm (mean and p95, where both have depth; the
signed mean says the hull lies in front), the true pixels the hull misses and the hull's pixels
outside the body (% of the body's area), the normals of the paper's stencils on the hull's
depth against the body's (mean angle over the interior), and, as the paper's method sees the
excess, the diffuse shading under 128 median-cut lights of the sky with its sun: nRMSE of the
irradiance at the hull's normals (the station's default, smoothed) against the body's.

Times are warm medians of ``--repeats`` calls at the full size, for 4, 8 and 16 views: the
silhouettes, the depth stage (OpenCL; the float64 numpy reference once), the texture and the
whole capture → SubjectFrame. Beside them, how far the float32 kernel's depth is from the
float64 reference's (relative, p99.9 of the pixels both give), and on how many pixels one of
them has depth and the other none.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from station.bench.common import arguments, parse, print_table
from station.core.console import ProgressBar, progress
from station.core.envmap import latlong_solid_angles
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet, irradiance
from station.core.products import EnvironmentMap
from station.core.rig import RigCapture
from station.drivers.environments import load_environment
from station.drivers.fake_rig import FakeRig
from station.kernels.runtime import runtime
from station.lighting.lights import LightsSettings, LightsStage
from station.report.accuracy import angle_deg, nrmse, subject_interior
from station.subject.hull.depth import hull_depth_reference
from station.subject.hull.silhouettes import SilhouetteSettings
from station.subject.hull.stage import HullSettings, HullStage
from station.subject.normals import NormalsSettings, NormalsStage

VIEWS = (4, 8, 16)
MISCALIBRATED: dict[str, Any] = {"calibration_error_deg": 0.2, "calibration_error_mm": 2.0}
NO_SHADOWS = SilhouetteSettings(shadow_ratio=1.0)
"""Silhouettes that take nothing darker than the plate for a shadow (the camouflage trade-off)."""
CASES: dict[str, tuple[dict[str, Any], SilhouetteSettings]] = {
    "true silhouettes": ({}, SilhouetteSettings()),
    "plate": ({}, SilhouetteSettings()),
    "noise": ({"noise": True}, SilhouetteSettings()),
    "camouflage": ({"camouflage": True}, SilhouetteSettings()),
    "camouflage, no shadow band": ({"camouflage": True}, NO_SHADOWS),
    "calibration": (MISCALIBRATED, SilhouetteSettings()),
    "all three": ({"noise": True, "camouflage": True, **MISCALIBRATED}, SilhouetteSettings()),
}
STENCILS = ("four", "eight", "smoothed")


def main() -> None:
    parser = arguments(__doc__, repeats=5)
    parser.add_argument("--quick", action="store_true", help="a 256² virtual view (CI)")
    args = parse(parser)
    size = 256 if args.quick else 512
    lights = _sky_lights()
    print(f"OpenCL: {runtime().device.describe()}")
    with progress(len(VIEWS) * len(CASES) + len(VIEWS) + 1, "hull") as bar:
        rows = [_accuracy(views, case, size, lights, bar) for views in VIEWS for case in CASES]
        print_table(
            f"hull depth against the body, virtual view {size}²",
            (
                "views",
                "case",
                "IoU min",
                "depth mean mm",
                "p95 mm",
                "signed mm",
                "missed %",
                "excess %",
                *(f"{s} °" for s in STENCILS),
                "shading nRMSE (smoothed)",
            ),
            rows,
        )
        print_table(
            f"time per capture, virtual view {size}², warm median ms of {args.repeats}",
            (
                "views",
                "silhouettes",
                "depth",
                "texture",
                "capture→frame",
                "fps",
                "depth numpy ×1",
                "kernel Δz/z p99.9",
                "mask px differ",
            ),
            [_times(views, size, args.repeats, bar) for views in VIEWS],
        )


def _fake(views: int, size: int, **options: Any) -> tuple[FakeRig, RigCapture]:
    fake = FakeRig(views=views, virtual_size=size, motion=False, **options)
    return fake, fake.read()


def _accuracy(views: int, case: str, size: int, lights: LightSet, bar: ProgressBar) -> tuple[object, ...]:
    bar.advance(0, f"{views} views, {case}")
    options, silhouettes_settings = CASES[case]
    fake, capture = _fake(views, size, **options)
    truth = fake.truth
    stage = HullStage(fake.rig, fake.backgrounds, HullSettings(silhouettes=silhouettes_settings))
    silhouettes = (
        truth.silhouettes if case == "true silhouettes" else stage.silhouettes(capture.images).silhouettes
    )
    iou = min((a & b).sum() / (a | b).sum() for a, b in zip(silhouettes, truth.silhouettes, strict=True))
    depth = stage.depth(silhouettes)
    body = truth.mask
    hull = np.isfinite(depth)
    both = body & hull
    error_mm = (depth[both] - truth.depth_m[both]) * 1e3
    hull_frame = SubjectFrame(depth, truth.albedo_rgb, fake.rig.virtual.intrinsics, 0.0, 0, "hull")
    interior = subject_interior(body, truth.part) & hull
    angles, shading = [], ""
    for stencil in STENCILS:
        normals = NormalsStage(NormalsSettings(stencil))(hull_frame)
        inner = interior & normals.valid
        angles.append(f"{angle_deg(normals.normals[inner], truth.normals[inner]).mean():.2f}")
        if stencil == NormalsSettings().method:  # the station's default normals shade the wall
            ours = irradiance(lights, normals.normals[inner].astype(np.float64))
            theirs = irradiance(lights, truth.normals[inner])
            shading = f"{nrmse(ours, theirs):.2%}"
    bar.step()
    return (
        views,
        case,
        f"{iou:.3f}",
        f"{np.abs(error_mm).mean():.1f}",
        f"{np.percentile(np.abs(error_mm), 95):.1f}",
        f"{error_mm.mean():+.1f}",
        f"{(body & ~hull).sum() / body.sum():.2%}",
        f"{(hull & ~body).sum() / body.sum():.2%}",
        *angles,
        shading,
    )


def _times(views: int, size: int, repeats: int, bar: ProgressBar) -> tuple[object, ...]:
    bar.advance(0, f"time, {views} views")
    fake, capture = _fake(views, size)
    stage = HullStage(fake.rig, fake.backgrounds)
    stage(capture)  # builds the kernels
    parts: dict[str, list[float]] = {"silhouettes": [], "depth": [], "texture": []}
    totals = []
    for _ in range(repeats):
        start = time.perf_counter()
        stage(capture)
        totals.append((time.perf_counter() - start) * 1e3)
        for name in parts:
            parts[name].append(stage.times_ms[name])
    silhouettes = stage.silhouettes(capture.images).silhouettes
    start = time.perf_counter()
    reference = hull_depth_reference(fake.rig, silhouettes)
    reference_ms = (time.perf_counter() - start) * 1e3
    kernel = stage.depth(silhouettes)
    both = np.isfinite(kernel) & np.isfinite(reference)
    relative = np.abs(kernel[both] - reference[both]) / reference[both]
    total = float(np.median(totals))
    bar.step()
    return (
        views,
        *(f"{np.median(parts[name]):.1f}" for name in parts),
        f"{total:.1f}",
        f"{1e3 / total:.0f}",
        f"{reference_ms:.0f}",
        f"{np.percentile(relative, 99.9):.1e}",
        int((np.isfinite(kernel) != np.isfinite(reference)).sum()),
    )


def _sky_lights() -> LightSet:
    """128 median-cut lights of the sky with its sun (the station's default lights)."""
    radiance = load_environment("sky", 128)
    solid = latlong_solid_angles(radiance.shape[1], radiance.shape[0])
    env = EnvironmentMap(radiance, np.ones(solid.shape, bool), solid, 0)
    return LightsStage(LightsSettings())(env)


if __name__ == "__main__":
    main()
