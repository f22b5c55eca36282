"""Normals: angular error against time per method, beside OpenCV's RgbdNormals.

    .venv/bin/python bench/normals.py [--repeats 10]

Fake subject (512², clean and with Kinect-like noise): mean angle to the analytic normals
over the subject's interior (:func:`station.report.accuracy.subject_interior`), and the median
time of one call: the numpy stage (the float64 reference), the OpenCL stage (the errors
are its), and the OpenCL kernel call alone (upload, kernel, download; the stage adds the
host's masking and points). OpenCV's RgbdNormals (window 5) runs on float32 points.
Real person frames (``../shared/data/person``, when present): the median angle between
each of ours and OpenCV's FALS, over the pixels both give.
"""

from __future__ import annotations

import statistics
import time

import cv2
import numpy as np
from common import arguments

from station.core.checkout import SHARED_DATA
from station.core.frames import Intrinsics, SubjectFrame
from station.core.imageio import read_image
from station.core.timing import median_ms
from station.drivers.fake_subject import FakeSubject
from station.kernels.normals import NormalsKernel
from station.kernels.runtime import runtime
from station.report.accuracy import angle_deg, subject_interior
from station.subject.normals import ADAPTIVE_CURVATURE, NORMAL_METHODS, NormalsSettings, NormalsStage

PERSON = SHARED_DATA / "person"
OPENCV = {
    "cv2 CROSS_PRODUCT": cv2.RgbdNormals_RGBD_NORMALS_METHOD_CROSS_PRODUCT,
    "cv2 FALS": cv2.RgbdNormals_RGBD_NORMALS_METHOD_FALS,
    "cv2 SRI": cv2.RgbdNormals_RGBD_NORMALS_METHOD_SRI,
}


def opencv_normals(frame: SubjectFrame, method: int) -> tuple[np.ndarray, float]:
    """OpenCV's normals turned into our camera frame (+Y up, looking down −Z), NaN where none."""
    k = frame.intrinsics
    height, width = frame.depth_m.shape
    z = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    points = np.dstack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z, np.zeros_like(z)]).astype(np.float32)
    matrix = np.array([[k.fx, 0, k.cx - 0.5], [0, k.fy, k.cy - 0.5], [0, 0, 1]])
    estimator = cv2.RgbdNormals_create(height, width, cv2.CV_32F, matrix, 5, 0, method)
    estimator.cache()
    start = time.perf_counter()
    raw = estimator.apply(points)
    ms = (time.perf_counter() - start) * 1e3
    normals = raw[..., :3] * np.array([1.0, -1.0, -1.0], np.float32)
    normals[~frame.mask] = np.nan
    return normals, ms


def main() -> None:
    repeats = arguments(__doc__, repeats=10).parse_args().repeats
    print(
        f"{'method':18s} {'clean °':>8s} {'noisy °':>8s} {'numpy ms':>9s} "
        f"{'OpenCL ms':>10s} {'kernel ms':>10s}"
    )
    frames = {noise: FakeSubject(noise=noise, motion=False) for noise in (False, True)}
    read = {noise: (subject.read(), subject.truth) for noise, subject in frames.items()}
    for name in NORMAL_METHODS:
        stage = NormalsStage(NormalsSettings(name, backend="numpy"))
        kernel = NormalsStage(NormalsSettings(name, backend="opencl"))
        errors = []
        for frame, truth in read.values():
            normals = kernel(frame)
            inner = subject_interior(frame.mask, truth.part) & normals.valid
            errors.append(angle_deg(normals.normals[inner], truth.normals[inner]).mean())
        ms = median_ms(lambda s=stage: s(read[True][0]), repeats)
        stage_ms = median_ms(lambda s=kernel: s(read[True][0]), 5 * repeats)
        frame = read[True][0]
        depth = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)
        call = NormalsKernel(runtime(), kernel.stencil, NormalsSettings().edge_threshold, ADAPTIVE_CURVATURE)
        k = frame.intrinsics
        call_ms = median_ms(lambda c=call, d=depth, lens=(k.fx, k.fy, k.cx, k.cy): c(d, lens), 5 * repeats)
        print(f"{name:18s} {errors[0]:8.3f} {errors[1]:8.2f} {ms:9.1f} {stage_ms:10.2f} {call_ms:10.2f}")
    for name, method in OPENCV.items():
        errors, times = [], []
        for frame, truth in read.values():
            normals, ms = opencv_normals(frame, method)
            times.append(ms)
            inner = subject_interior(frame.mask, truth.part) & np.all(np.isfinite(normals), axis=-1)
            errors.append(angle_deg(normals[inner], truth.normals[inner]).mean())
        print(f"{name:18s} {errors[0]:8.3f} {errors[1]:8.2f} {statistics.median(times):7.1f}")
    depths = sorted(PERSON.glob("*_depth.png")) if PERSON.is_dir() else []
    if not depths:
        print(f"person frames not present at {PERSON}")
        return
    print(f"\n{len(depths)} real Kinect frames: median angle to OpenCV FALS")
    k = Intrinsics(525.0, 525.0, 320.5, 240.5, 640, 480)  # the files' OpenCV K, centres at +0.5
    for name in NORMAL_METHODS:
        medians = []
        for path in depths:
            millimetres = read_image(path)[..., 0].astype(np.float64)
            depth = np.where(millimetres > 0, millimetres / 1000.0, np.nan)
            frame = SubjectFrame(depth, np.ones((480, 640, 3), np.float32), k, 0.0, 0, "person")
            ours = NormalsStage(NormalsSettings(name, backend="numpy"))(frame)
            theirs, _ = opencv_normals(frame, OPENCV["cv2 FALS"])
            both = ours.valid & np.all(np.isfinite(theirs), axis=-1)
            medians.append(np.median(angle_deg(ours.normals[both], theirs[both])))
        print(f"  {name:10s} {np.median(medians):6.2f}° (frames {min(medians):.2f}–{max(medians):.2f}°)")


if __name__ == "__main__":
    main()
