"""Sweeps of Site A's first stages: response method × exposures on the fake, and the
methods' consistency on the real Memorial sequence."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import cv2
import numpy as np

from station.core import checkout
from station.core.calibration import InverseResponse, NoiseModel
from station.core.frames import Bracket
from station.core.timing import median_ms
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.files import FilesCamera
from station.hdr.merge import merge_reference
from station.hdr.response import (
    RESPONSE_METHODS,
    cross_exposure_consistency,
    opencv_response,
    recover_response,
)
from station.report.scene import Scene
from station.report.sweeps.common import Budget, NotMeasuredError, Plot, RelightTiming, Rows, absent, sweep

__all__ = ["memorial_sweep", "merge_sweep"]


def _fitted(bracket: Bracket, method: str) -> InverseResponse:
    return recover_response(bracket, method).response


def _radiance_error(radiance: np.ndarray, truth: np.ndarray, measured: np.ndarray) -> float:
    """Median relative error after the one global scale a recovered response leaves free."""
    r, t = radiance[measured].astype(np.float64), truth[measured].astype(np.float64)
    scale = np.median(t / np.maximum(r, 1e-30))
    return float(np.median(np.abs(r * scale - t) / t))


@sweep(
    "merge",
    "Merge: response method × exposures",
    plot=Plot("ms", "error", "method", "exposures", ordered=True),
)
def merge_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """The fake 8-bit camera (200² probe, noisy), exposures 2 stops apart: the response fitted from
    the bracket by each method (and OpenCV's CalibrateDebevec + MergeDebevec), then merged; median
    relative radiance error against the true radiance over pixels measured in some frame; ms: fit
    plus merge."""
    camera = FakeMirrorBallCamera(width=200, height=200, bits=8, env_height=128, supersample=1)
    truth = camera.truth.radiance
    for count in (2, 3, 5):
        exposures = tuple(1 / 30 / 4.0**k for k in reversed(range(count)))
        bracket = camera.capture_bracket(exposures)
        exact = merge_reference(bracket, camera.factory_calibration().response)
        measured = ~(exact.saturated | exact.dark).any(axis=-1) & camera.truth.ball_mask
        for method in RESPONSE_METHODS:

            def ours(m: str = method, b: Bracket = bracket) -> np.ndarray:
                fit = recover_response(b, m)
                return merge_reference(b, fit.response, NoiseModel()).radiance

            yield _merge_row(f"{method}", count, ours, truth, measured, budget)

        def opencv(b: Bracket = bracket) -> np.ndarray:
            response = opencv_response(b, "debevec")
            images = [np.ascontiguousarray(f.pixels[..., ::-1]) for f in b.frames]
            times = np.array(b.exposures_s, np.float32)
            crf = response.table[:, None, ::-1].astype(np.float32)
            return cv2.createMergeDebevec().process(images, times, crf)[..., ::-1]

        yield _merge_row("cv2 Debevec", count, opencv, truth, measured, budget)


def _merge_row(
    method: str,
    count: int,
    work: Callable[[], np.ndarray],
    truth: np.ndarray,
    measured: np.ndarray,
    budget: Budget,
) -> dict:
    start = time.perf_counter()
    radiance = work()
    first_ms = (time.perf_counter() - start) * 1e3
    ms = first_ms if budget.quick else median_ms(work, max(1, budget.repeats // 4))
    return {
        "method": method,
        "exposures": count,
        "error": _radiance_error(radiance, truth, measured),
        "ms": ms,
    }


@sweep("memorial", "Response recovery on the real Memorial sequence")
def memorial_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """No truth here: the cross-exposure consistency, the RMS in stops of (g(Z_a) − g(Z_b)) −
    log(t_a/t_b) over well-exposed pixel pairs, per channel, for each method and OpenCV; ms of the
    fit. Skipped in the quick report and where ../shared/data/memorial is absent."""
    memorial = checkout.SHARED_DATA / "memorial"
    if budget.quick:
        raise NotMeasuredError("The quick report leaves it out (it fits every method to 16 real frames).")
    if not memorial.is_dir():
        raise NotMeasuredError(absent("The real Memorial sequence", memorial))
    bracket = FilesCamera(str(memorial)).capture_bracket()
    fits: dict[str, Callable[[], InverseResponse]] = {
        method: partial(_fitted, bracket, method) for method in RESPONSE_METHODS
    }
    fits["cv2 debevec"] = partial(opencv_response, bracket, "debevec")
    for name, fit in fits.items():
        start = time.perf_counter()
        response = fit()
        ms = (time.perf_counter() - start) * 1e3
        red, green, blue = cross_exposure_consistency(bracket, response)
        yield {"method": name, "stops_r": red, "stops_g": green, "stops_b": blue, "fit_ms": ms}
