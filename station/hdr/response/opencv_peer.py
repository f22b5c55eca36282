"""OpenCV's own response recovery, kept beside ours as the peer that benchmarks and tests
compare against."""

from __future__ import annotations

import cv2
import numpy as np

from station.core.calibration import InverseResponse
from station.core.errors import StationError
from station.core.frames import Bracket

__all__ = ["OPENCV_CALIBRATORS", "opencv_response"]


OPENCV_CALIBRATORS = {"debevec": "createCalibrateDebevec", "robertson": "createCalibrateRobertson"}
"""Our method names → OpenCV's factory of the same method."""


def opencv_response(bracket: Bracket, method: str = "debevec") -> InverseResponse:
    """OpenCV's curve for an 8-bit bracket as an InverseResponse (NaN codes zeroed, made monotonic)."""
    if bracket.bit_depth != 8:
        raise StationError(f"OpenCV calibrates 8-bit brackets only, not {bracket.bit_depth}-bit")
    images = [np.ascontiguousarray(f.pixels[..., ::-1]) for f in bracket.frames]
    times = np.array([f.exposure_s * f.gain for f in bracket.frames], np.float32)
    curve = getattr(cv2, OPENCV_CALIBRATORS[method])().process(images, times)[:, 0, ::-1].astype(np.float64)
    curve = np.where(np.isfinite(curve), curve, 0.0)
    curve = np.maximum.accumulate(np.maximum(curve, 1e-12), axis=0)
    return InverseResponse(8, curve / curve[-1])
