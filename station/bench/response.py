"""Response recovery figures against the fake's truth, and Memorial consistency; each method and OpenCV.

    station bench response   (``--repeats`` is accepted and unused: each fit runs once)

Fake camera (400×400, 10-bit, sky with an 18% grey card), 3 exposures 2 stops apart,
clean and noisy: the RMS error in stops of log2(recovered inverse response) − log2(true)
over the codes the data constrained, after removing each channel's free scale; the
merged radiance's median relative error (curves balanced on one view of the grey card,
one global scale removed); R/G and B/G on another view of the card; and the fit time. OpenCV's
CalibrateDebevec and CalibrateRobertson run on the same brackets.

Memorial (``../shared/data/memorial``, when present): the cross-exposure consistency
RMS of (g(Za) − g(Zb)) − log2(ta/tb) per channel for each method and for OpenCV.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from station.bench.common import parse_arguments, print_table
from station.core.calibration import NoiseModel
from station.core.checkout import SHARED_DATA
from station.core.console import ProgressBar, progress
from station.core.frames import Bracket
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.files import FilesCamera
from station.hdr.merge import merge_reference
from station.hdr.response import (
    OPENCV_CALIBRATORS,
    RESPONSE_METHODS,
    cross_exposure_consistency,
    opencv_response,
    recover_response,
)

TWO_STOPS = (1 / 64, 1 / 16, 1 / 4)
GREY = (0, 388, 12, 12)  # balance on the card's lower-left view ...
CHECK = (388, 388, 12, 12)  # ... and judge on its lower-right one, pixels the balance never saw
MEMORIAL = SHARED_DATA / "memorial"


def _stops_error(table: np.ndarray, truth: np.ndarray, spans) -> np.ndarray:
    errors = []
    for c, (lo, hi) in enumerate(spans):
        d = np.log2(np.maximum(table[lo : hi + 1, c], 1e-300)) - np.log2(truth[lo : hi + 1, c])
        errors.append(np.sqrt(np.mean((d - d.mean()) ** 2)))
    return np.array(errors)


def _radiance_error(bracket, response, truth) -> tuple[float, np.ndarray]:
    hdr = merge_reference(bracket, response, NoiseModel())
    measured = ~(hdr.saturated | hdr.dark)
    scale = np.median(hdr.radiance[measured] / truth[measured])
    relative = np.abs(hdr.radiance / scale - truth)[measured] / truth[measured]
    x, y, w, h = CHECK
    patch = hdr.radiance[y : y + h, x : x + w].reshape(-1, 3).mean(axis=0)
    return float(np.median(relative)), patch / patch[1]


def fake_figures(bar: ProgressBar) -> None:
    for noise in (False, True):
        camera = FakeMirrorBallCamera(width=400, height=400, bits=10, noise=noise, env="sky")
        truth_table = camera.factory_calibration().response.table
        bracket = camera.capture_bracket(TWO_STOPS)
        rows: list[tuple[object, ...]] = []
        spans = None
        for method in RESPONSE_METHODS:
            bar.advance(0, f"{'noisy' if noise else 'clean'} fake, {method}")
            start = time.perf_counter()
            fit = recover_response(bracket, method, grey=GREY)
            seconds = time.perf_counter() - start
            spans = spans or fit.constrained_codes
            stops = _stops_error(fit.response.table, truth_table, fit.constrained_codes)
            error, grey = _radiance_error(bracket, fit.response, camera.truth.radiance)
            rows.append(
                (method, _stops(stops), f"{error:.4f}", f"{grey[0]:.4f}", f"{grey[2]:.4f}", f"{seconds:.2f}")
            )
            bar.step()
        for method in OPENCV_CALIBRATORS:
            response = opencv_response(_as_8bit(bracket), method)
            table = response.table[np.round(np.arange(1024) * 255 / 1023).astype(int)]
            stops = _stops_error(table, truth_table, spans or ())
            rows.append((f"cv2 {method} (8-bit)", _stops(stops), "", "", "", ""))
        print_table(
            f"fake camera, 3 exposures 2 stops apart, {'noisy' if noise else 'clean'}",
            ("method", "stops RMS R G B", "radiance median", "grey R/G", "grey B/G", "fit s"),
            rows,
        )


def _stops(stops: np.ndarray) -> str:
    return " ".join(f"{v:.4f}" for v in stops)


def _as_8bit(bracket: Bracket) -> Bracket:
    """The same bracket quantised to 8 bits, for OpenCV's 8-bit-only calibrators."""
    return Bracket.of(
        [
            replace(f, pixels=np.rint(f.pixels * (255 / f.max_code)).astype(np.uint8), bit_depth=8)
            for f in bracket.frames
        ]
    )


def memorial_figures(bar: ProgressBar) -> None:
    if not MEMORIAL.is_dir():
        print(f"\nMemorial: skipped, {MEMORIAL} is absent")
        return
    bracket = FilesCamera(str(MEMORIAL)).capture_bracket()
    rows = []
    for method in RESPONSE_METHODS:
        bar.advance(0, f"Memorial, {method}")
        fit = recover_response(bracket, method)
        rows.append((method, _stops(np.asarray(cross_exposure_consistency(bracket, fit.response)))))
        bar.step()
    for method in OPENCV_CALIBRATORS:
        response = opencv_response(bracket, method)
        rows.append((f"cv2 {method}", _stops(np.asarray(cross_exposure_consistency(bracket, response)))))
    print_table("Memorial, cross-exposure consistency RMS (stops) per channel", ("method", "R G B"), rows)


def main() -> None:
    parse_arguments(__doc__, repeats=1)
    steps = len(RESPONSE_METHODS) * (3 if MEMORIAL.is_dir() else 2)
    with progress(steps, "response") as bar:
        fake_figures(bar)
        memorial_figures(bar)


if __name__ == "__main__":
    main()
