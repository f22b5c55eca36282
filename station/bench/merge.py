"""Merge time and accuracy: ours (OpenCL table lookup, and the numpy reference) against OpenCV.

    station bench merge [--repeats 30]

On a 360×360 probe crop from the fake camera (8-bit, noisy), for 3 and 5 exposures, it
prints the median time over repeats of ``MergeStage`` on the selected OpenCL device, the
float64 numpy reference, ``cv2.createMergeDebevec`` and ``cv2.createMergeRobertson`` on
the same bracket with the same (true) response, and each one's median relative radiance
error against the fake's true radiance over pixels that every method measured.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import cv2
import numpy as np

from station.bench.common import parse_arguments, print_table
from station.core.calibration import Calibration
from station.core.console import progress
from station.core.frames import Bracket
from station.core.timing import median_ms
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeStage, merge_reference
from station.kernels.runtime import runtime

BRACKETS = {3: (1 / 7680, 1 / 480, 1 / 30), 5: (1 / 30720, 1 / 7680, 1 / 1920, 1 / 480, 1 / 30)}


def _ours(stage: MergeStage, bracket: Bracket) -> np.ndarray:
    return stage(bracket).radiance


def _reference(bracket: Bracket, calibration: Calibration) -> np.ndarray:
    return merge_reference(bracket, calibration.response, calibration.noise).radiance


def _opencv(
    merger: cv2.MergeExposures, images: list[np.ndarray], times: np.ndarray, crf: np.ndarray
) -> np.ndarray:
    return np.asarray(merger.process(images, times, crf))[..., ::-1]


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=30).repeats
    camera = FakeMirrorBallCamera(width=360, height=360, bits=8)
    calibration = camera.factory_calibration()
    truth = camera.truth.radiance
    print(f"OpenCL device: {runtime().device.describe()}")
    crf = calibration.response.table[:, None, ::-1].astype(np.float32)  # OpenCV wants BGR, (256, 1, 3)
    rows = []
    with progress(len(BRACKETS) * 4, "merge") as bar:
        for count, exposures in BRACKETS.items():
            bracket = camera.capture_bracket(exposures)
            images = [np.ascontiguousarray(f.pixels[..., ::-1]) for f in bracket.frames]
            times = np.array(bracket.exposures_s, np.float32)
            stage = MergeStage(calibration.response, calibration.noise)
            debevec, robertson = cv2.createMergeDebevec(), cv2.createMergeRobertson()
            results: dict[str, Callable[[], np.ndarray]] = {
                "ours, OpenCL": partial(_ours, stage, bracket),
                "ours, numpy float64": partial(_reference, bracket, calibration),
                "cv2 MergeDebevec": partial(_opencv, debevec, images, times, crf),
                "cv2 MergeRobertson": partial(_opencv, robertson, images, times, crf),
            }
            measured = ~(merge_reference(bracket, calibration.response).saturated.any(axis=-1))
            base = None
            for name, work in results.items():
                bar.advance(0, f"{count} exposures, {name}")
                ms = median_ms(work, repeats)
                radiance = np.asarray(work(), np.float64)
                error = np.abs(radiance - truth)[measured] / truth[measured]
                base = base or ms
                rows.append((count, name, f"{ms:.2f}", f"{ms / base:.1f}×", f"{np.median(error):.4f}"))
                bar.step()
    print_table(
        f"360×360 8-bit noisy probe, true response; median of {repeats}",
        ("exposures", "merge", "ms", "vs ours", "median rel. error"),
        rows,
    )


if __name__ == "__main__":
    main()
