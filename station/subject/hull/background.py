"""What the silhouettes' background models share (:mod:`station.subject.hull.silhouettes`): the
:data:`Foreground` a model is, and the sensor noise σ of a frame against its plate, which sets
both models' thresholds in noise units.

The noise is a robust σ of the frame's absolute difference from its plate, per channel in sRGB
codes (where sensor noise is nearly even): the median absolute difference first (robust while
the subject and its shadow cover under half the image), then the RMS difference over the pixels
within :data:`NOISE_WINDOW_SIGMAS` of it, which is the background alone
(:func:`difference_sigma_codes`).
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

__all__ = ["NOISE_FLOOR_CODES", "Foreground", "difference_sigma_codes", "noise_sigma_codes"]

NOISE_FLOOR_CODES = 0.5
"""The least noise σ a channel is given: two uint8 quantisations apart differ by σ ≈ 0.41 codes,
so a noise-free (synthetic, or heavily compressed) camera still gets a threshold of a few codes."""
NOISE_STRIDE_PX = 4
"""The noise estimate reads every fourth pixel along both axes: 19,200 samples of a 640 × 480
image, σ to about 1%, in a sixteenth of the time."""
NOISE_WINDOW_SIGMAS = 5.0
"""The noise's second pass keeps pixels whose difference is under this many first-pass σ in
every channel: the subject and its shadow fall out, and the truncation of the noise itself costs
under 1% of σ (the first pass overestimates σ, if anything, so the window is at least this wide)."""
MAD_TO_SIGMA = 1.4826
"""σ of a normal distribution over its median absolute deviation."""

Foreground = Callable[[np.ndarray], np.ndarray]
"""A camera's background model: its (undistorted) uint8 RGB image → raw foreground, bool (H, W)."""


def noise_sigma_codes(image: np.ndarray, plate: np.ndarray) -> np.ndarray:
    """The noise σ (3,) of ``image`` − ``plate`` per channel, in codes, robust to the subject
    (:func:`difference_sigma_codes` of their absolute difference)."""
    return difference_sigma_codes(cv2.absdiff(image, plate))


def difference_sigma_codes(difference: np.ndarray) -> np.ndarray:
    """The noise σ (3,) per channel, in codes, of a frame's absolute difference from its plate
    (uint8 (H, W, 3)), robust to the subject.

    First pass: 1.4826 × the median absolute difference (a robust σ while the subject and its
    shadow cover under half the image, if biased up by them and coarse on integer codes).
    Second pass: the RMS difference over the pixels within :data:`NOISE_WINDOW_SIGMAS` first-pass
    σ in every channel, which is the background alone. Both on every
    :data:`NOISE_STRIDE_PX`-th pixel, and at least :data:`NOISE_FLOOR_CODES`. The codes are whole
    numbers, so the median comes from each channel's histogram and the window is a box of codes.
    """
    step = NOISE_STRIDE_PX
    samples = np.ascontiguousarray(difference[::step, ::step])
    flat = samples.reshape(-1, 3)
    middle = (len(flat) - 1) // 2, len(flat) // 2  # the median's ranks (two for an even count)
    median = np.empty(3)
    for channel in range(3):
        ranks = np.cumsum(np.bincount(flat[:, channel], minlength=256))
        median[channel] = np.mean(np.searchsorted(ranks, middle, side="right"))
    first = np.maximum(MAD_TO_SIGMA * median, NOISE_FLOOR_CODES)
    below = np.ceil(NOISE_WINDOW_SIGMAS * first) - 1  # |d| < 5σ for whole codes
    background = cv2.inRange(samples, (0, 0, 0), tuple(below.tolist()))
    if not background.any():
        return first
    mean, deviation = cv2.meanStdDev(samples, mask=background)
    return np.maximum(np.sqrt(mean[:, 0] ** 2 + deviation[:, 0] ** 2), NOISE_FLOOR_CODES)
