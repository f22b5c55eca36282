"""Normals: angular error against time per method, beside OpenCV's RgbdNormals.

    station bench normals [--repeats 10]

Fake subject (512², clean and with Kinect-like noise): mean angle to the analytic normals
over the subject's interior (:func:`station.report.accuracy.subject_interior`), and the median
time of one call: the numpy stage (the float64 reference), the OpenCL stage (the errors
are its), and the OpenCL kernel call alone (upload, kernel, download; the stage adds the
host's masking and points). OpenCV's RgbdNormals (window 5) runs on float32 points.
Real person frames (``../shared/data/person``, when present, with their masks and camera.xml):
the median angle between each of ours and the 15 px integral-image reference normal map
(:func:`station.subject.depth_noise.reference_normals`) and OpenCV's FALS, over the pixels both
give; then the noise of the real frames beside the fake's: σ / z² from 7×7 plane-fit
residuals, σ by depth (the fake at its 1.3 m, and seen as the Kinect saw the person: 640×480,
525 px, 0.9 m), and the fraction of the outline that borders a hole.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from functools import partial

import cv2
import numpy as np

from station.bench.common import parse_arguments, print_table
from station.bench.normals_peer import normals_against_opencv
from station.core.checkout import SHARED_DATA
from station.core.console import ProgressBar, progress
from station.core.frames import SubjectFrame
from station.core.imageio import read_image
from station.core.lens_file import read_lens_file
from station.core.timing import median_ms
from station.drivers.depth_image import read_depth_frame
from station.drivers.fake_subject import FakeSubject, SubjectTruth
from station.kernels.normals import NormalsKernel
from station.kernels.runtime import runtime
from station.report.accuracy import angle_deg, subject_interior
from station.subject.depth_noise import reference_normals, sigma_by_depth, sigma_over_z2, silhouette_holes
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
    u, v = np.meshgrid(np.arange(width), np.arange(height))  # OpenCV's convention, as ours
    points = np.dstack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z, np.zeros_like(z)]).astype(np.float32)
    matrix = np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]])
    estimator = cv2.RgbdNormals.create(height, width, cv2.CV_32F, matrix, 5, 0, method)
    estimator.cache()
    start = time.perf_counter()
    raw = np.asarray(estimator.apply(points))
    ms = (time.perf_counter() - start) * 1e3
    normals = raw[..., :3] * np.array([1.0, -1.0, -1.0], np.float32)
    normals[~frame.mask] = np.nan
    return normals, ms


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=10).repeats
    frames = {noise: FakeSubject(noise=noise, motion=False) for noise in (False, True)}
    read = {noise: (subject.read(), subject.truth) for noise, subject in frames.items()}
    steps = len(NORMAL_METHODS) + len(OPENCV) + (len(NORMAL_METHODS) + 1 if PERSON.is_dir() else 0)
    with progress(steps, "normals") as bar:
        rows = [_ours(name, read, repeats, bar) for name in NORMAL_METHODS]
        rows += [_theirs(name, method, read, bar) for name, method in OPENCV.items()]
        print_table(
            f"fake subject 512²: mean angle to the truth, median ms of {repeats}",
            ("method", "clean °", "noisy °", "numpy ms", "OpenCL ms", "kernel ms"),
            rows,
        )
        real_frames(read[True][0], read[True][1].normals, bar)
        peer = _person()[0][0] if PERSON.is_dir() else read[True][0]
        height, width = peer.depth_m.shape
        print_table(
            f"the live loop's normals on the device against OpenCV, {width}×{height} "
            f"({'a real Kinect frame' if PERSON.is_dir() else 'the noisy fake'}), median ms of {repeats}",
            ("method", "ms"),
            normals_against_opencv(peer, repeats),
        )


Truths = dict[bool, tuple[SubjectFrame, SubjectTruth]]
"""The fake subject's frame and truth, clean (False) and noisy (True)."""


def _ours(name: str, read: Truths, repeats: int, bar: ProgressBar) -> tuple[object, ...]:
    """One of our methods: its error on clean and noisy depth (OpenCL stage), and its times."""
    bar.advance(0, name)
    stage = NormalsStage(NormalsSettings(name, backend="numpy"))
    kernel = NormalsStage(NormalsSettings(name, backend="opencl"))
    errors = []
    for frame, truth in read.values():
        normals = kernel(frame)
        inner = subject_interior(frame.mask, truth.part) & normals.valid
        errors.append(angle_deg(normals.normals[inner], truth.normals[inner]).mean())
    frame = read[True][0]
    ms = median_ms(partial(stage, frame), repeats)
    stage_ms = median_ms(partial(kernel, frame), 5 * repeats)
    depth = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)
    call = NormalsKernel(runtime(), kernel.stencil, NormalsSettings().edge_threshold, ADAPTIVE_CURVATURE)
    k = frame.intrinsics
    call_ms = median_ms(partial(call, depth, (k.fx, k.fy, k.cx, k.cy)), 5 * repeats)
    bar.step()
    return name, f"{errors[0]:.3f}", f"{errors[1]:.2f}", f"{ms:.1f}", f"{stage_ms:.2f}", f"{call_ms:.2f}"


def _theirs(name: str, method: int, read: Truths, bar: ProgressBar) -> tuple[object, ...]:
    """One of OpenCV's methods: its error on clean and noisy depth, and its time (once each)."""
    bar.advance(0, name)
    errors, times = [], []
    for frame, truth in read.values():
        normals, ms = opencv_normals(frame, method)
        times.append(ms)
        inner = subject_interior(frame.mask, truth.part) & np.all(np.isfinite(normals), axis=-1)
        errors.append(angle_deg(normals[inner], truth.normals[inner]).mean())
    bar.step()
    return name, f"{errors[0]:.3f}", f"{errors[1]:.2f}", f"{statistics.median(times):.1f}", "", ""


def _person() -> list[tuple[SubjectFrame, np.ndarray]]:
    """The person frames: millimetre depth on the person (their masks), through their camera.xml,
    and where the sensor gave no reading (a stored 0)."""
    frames = []
    for path in sorted(PERSON.glob("*_depth.png")):
        stem = str(path)[: -len("_depth.png")]
        lens = read_lens_file(f"{stem}_camera.xml")
        frame = read_depth_frame(str(path), 0.001, lens, mask=f"{stem}_mask.jpg")
        frames.append((frame, read_image(path)[..., 0] == 0))
    return frames


def real_frames(fake: SubjectFrame, fake_normals: np.ndarray, bar: ProgressBar) -> None:
    """The methods on the real frames, and the real frames' noise beside the fake's."""
    if not PERSON.is_dir():
        print(f"\nreal Kinect frames: skipped, {PERSON} is absent")
        return
    frames, no_reading = zip(*_person(), strict=True)
    references = [reference_normals(frame.depth_m, frame.intrinsics) for frame in frames]
    fals = [opencv_normals(frame, OPENCV["cv2 FALS"])[0] for frame in frames]
    rows = []
    for name in NORMAL_METHODS:
        bar.advance(0, f"{name} on the real frames")
        stage = NormalsStage(NormalsSettings(name, backend="numpy"))
        to_reference: list[float] = []
        to_fals: list[float] = []
        for frame, reference, theirs in zip(frames, references, fals, strict=True):
            ours = stage(frame)
            for truth, medians in ((reference, to_reference), (theirs, to_fals)):
                both = ours.valid & np.all(np.isfinite(truth), axis=-1)
                medians.append(float(np.median(angle_deg(ours.normals[both], truth[both]))))
        spread = f"{min(to_reference):.2f}–{max(to_reference):.2f}°"
        rows.append((name, f"{np.median(to_reference):.2f}°", spread, f"{np.median(to_fals):.2f}°"))
        bar.step()
    print_table(
        f"{len(frames)} real Kinect frames: median angle",
        ("method", "to the reference", "frames", "to OpenCV FALS"),
        rows,
    )
    bar.advance(0, "noise of the real frames")
    _noise(frames, no_reading, fake, fake_normals)
    bar.step()


def _noise(
    frames: Sequence[SubjectFrame],
    no_reading: Sequence[np.ndarray],
    fake: SubjectFrame,
    fake_normals: np.ndarray,
) -> None:
    """σ / z², the outline bordering a hole, and σ by depth bin, real beside fake."""
    ks = [sigma_over_z2(frame.depth_m) for frame in frames]
    holes = [silhouette_holes(frame.mask, hole) for frame, hole in zip(frames, no_reading, strict=True)]
    fake_depth = fake.depth_m.astype(np.float64)
    on_body = np.all(np.isfinite(fake_normals), axis=-1)
    fake_holes = silhouette_holes(np.isfinite(fake_depth), on_body & np.isnan(fake_depth))
    print_table(
        "noise: σ/z² from 7×7 plane fits (per metre), outline bordering a hole",
        ("depth", "σ/z²", "frames", "outline on a hole"),
        [
            ("real", f"{np.median(ks):.3e}", f"{min(ks):.3e}–{max(ks):.3e}", f"{np.median(holes):.3f}"),
            ("fake", f"{sigma_over_z2(fake_depth):.3e}", "", f"{fake_holes:.3f}"),
        ],
    )
    edges = np.round(np.arange(0.75, 1.5, 0.05), 2)
    by_frame = np.array([sigma_by_depth(frame.depth_m, edges)[0] for frame in frames])
    real_sigma = np.array(
        [np.median(b[np.isfinite(b)]) if np.isfinite(b).any() else np.nan for b in by_frame.T]
    )
    kinect_view = FakeSubject(width=640, height=480, focal_px=525.0, distance_m=0.9, noise=True, motion=False)
    fake_sigma = np.fmin(  # the two views' depths do not overlap: each bin has one of them or neither
        sigma_by_depth(fake_depth, edges)[0],
        sigma_by_depth(kinect_view.read().depth_m.astype(np.float64), edges)[0],
    )
    print_table(
        "σ(z) by depth bin, mm",
        ("depth m", "real", "fake"),
        [
            (f"{lo:.2f}–{hi:.2f}", f"{r * 1e3:.2f}", f"{f * 1e3:.2f}")
            for lo, hi, r, f in zip(edges[:-1], edges[1:], real_sigma, fake_sigma, strict=True)
            if np.isfinite(r) or np.isfinite(f)
        ],
    )


if __name__ == "__main__":
    main()
