"""Sweeps of Site B's knobs: the normal stencils, and float32 against float64."""

from __future__ import annotations

from functools import partial

import numpy as np

from station.core import checkout
from station.core.lens_file import read_lens_file
from station.core.timing import median_ms
from station.drivers.depth_image import read_depth_frame
from station.drivers.fake_subject import FakeSubject
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import angle_deg, nrmse, subject_interior
from station.report.scene import Scene
from station.report.sweeps.common import (
    PLASTIC,
    Budget,
    NotMeasuredError,
    Plot,
    RelightTiming,
    Rows,
    absent,
    sweep,
)
from station.subject.depth_noise import reference_normals
from station.subject.normals import NORMAL_METHODS, NormalsSettings, NormalsStage
from station.subject.phong import phong
from station.subject.phong_opencl import OpenClPhong

__all__ = ["normals_sweep", "precision_sweep"]


@sweep(
    "normals",
    "Normals: stencil and smoothing, clean and noisy fake depth, and real Kinect depth",
    plot=Plot("opencl_ms", "error_deg", "depth", "method", default=(("method", NormalsSettings().method),)),
)
def normals_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """Fake subject (512², clean and with its Kinect noise): mean angle (°) to the analytic normals
    over its interior. Real Kinect frames (../shared/data/person, 640×480, with their masks and
    camera.xml; not in the quick report or where absent): median angle to a 15 px integral-image
    normal map (:func:`station.subject.depth_noise.reference_normals`), median over frames 0, 4, 8.
    ms per frame: numpy (float64 reference) and OpenCL stage."""
    for noise in (False, True):
        source = FakeSubject(noise=noise, motion=False)
        frame = source.read()
        inner = subject_interior(frame.mask, source.truth.part)
        for method in NORMAL_METHODS:
            numpy_stage = NormalsStage(NormalsSettings(method, backend="numpy"))
            opencl_stage = NormalsStage(NormalsSettings(method, backend="opencl"))
            normals = opencl_stage(frame)
            good = inner & normals.valid
            yield {
                "depth": "noisy" if noise else "clean",
                "method": method,
                "error_deg": float(angle_deg(normals.normals[good], source.truth.normals[good]).mean()),
                "numpy_ms": median_ms(partial(numpy_stage, frame), max(2, budget.repeats // 2)),
                "opencl_ms": median_ms(partial(opencl_stage, frame), budget.repeats),
            }
    person = checkout.SHARED_DATA / "person"
    if budget.quick:
        raise NotMeasuredError("The real Kinect rows, which the quick report does not measure.")
    if not person.is_dir():
        raise NotMeasuredError("The real Kinect rows: " + absent("the Kinect frames", person))
    frames = []
    for index in (0, 4, 8):
        stem = person / f"{index:010d}"
        lens = read_lens_file(f"{stem}_camera.xml")
        frames.append(read_depth_frame(f"{stem}_depth.png", 0.001, lens, mask=f"{stem}_mask.jpg"))
    references = [reference_normals(f.depth_m, f.intrinsics) for f in frames]
    for method in NORMAL_METHODS:
        numpy_stage = NormalsStage(NormalsSettings(method, backend="numpy"))
        opencl_stage = NormalsStage(NormalsSettings(method, backend="opencl"))
        errors = []
        for frame, reference in zip(frames, references, strict=True):
            normals = opencl_stage(frame)
            both = normals.valid & np.all(np.isfinite(reference), axis=-1)
            errors.append(float(np.median(angle_deg(normals.normals[both], reference[both]))))
        yield {
            "depth": "kinect",
            "method": method,
            "error_deg": float(np.median(errors)),
            "numpy_ms": median_ms(partial(numpy_stage, frames[0]), 2),
            "opencl_ms": median_ms(partial(opencl_stage, frames[0]), max(2, budget.repeats // 2)),
        }


@sweep("precision", "Precision: the float32 OpenCL kernel against the float64 reference")
def precision_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """The same lights and material through both; max relative difference (over pixels above 1e-3 of
    the peak) and nRMSE, per path, at 512²; ms of each."""
    p = timing.pixels
    height, width = scene.env.solid_angle_sr.shape
    specular_map = PhongPrefilter(PLASTIC.shininess, width, height)(scene.env.radiance, 0)
    lights = LightsStage(LightsSettings("median-cut", 128), sh9=True)(scene.env)
    for diffuse, specular in (("lights", "lights"), ("lights", "prefiltered"), ("sh9", "prefiltered")):
        spec = specular_map if specular == "prefiltered" else None
        kernel = OpenClPhong(
            PLASTIC, diffuse=diffuse, specular=specular, map_height=specular_map.radiance.shape[0]
        )
        f32 = kernel(p.normals, p.views, p.albedo, lights, np.eye(3), spec).astype(np.float64)
        f64 = phong(
            p.normals, p.views, p.albedo, lights, PLASTIC, np.eye(3), specular_map=spec, diffuse=diffuse
        )
        big = np.abs(f64) > 1e-3 * np.abs(f64).max()
        yield {
            "path": f"{diffuse} diffuse, {specular} specular",
            "max_rel": float(np.max(np.abs(f32 - f64)[big] / np.abs(f64)[big])),
            "nrmse": nrmse(f32, f64),
            "float32_ms": median_ms(
                partial(kernel, p.normals, p.views, p.albedo, lights, np.eye(3), spec), budget.repeats
            ),
            "float64_ms": median_ms(
                partial(
                    phong,
                    p.normals,
                    p.views,
                    p.albedo,
                    lights,
                    PLASTIC,
                    np.eye(3),
                    specular_map=spec,
                    diffuse=diffuse,
                ),
                max(2, budget.repeats // 4),
            ),
        }
