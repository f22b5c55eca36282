"""The ``plate`` background model of the silhouettes (:mod:`station.subject.hull.silhouettes`):
Horprasert, Harwood & Davis 1999, "A Statistical Approach for Real-time Robust Background
Subtraction and Shadow Detection" (ICCV FRAME-RATE workshop). A pixel's colour I is split against
the plate's E into a brightness distortion α = I·E / |E|² (along the line through E) and a
chromaticity distortion |I − αE| (off it). A shadow scales the light on the background, so it moves
α down and leaves the chromaticity alone: a pixel is background when the chromaticity distortion is
within ``threshold_sigmas`` noise σ and α|E| lies from ``shadow_ratio``·|E| − kσ to |E| + kσ. It
runs on the sRGB codes, where sensor noise is nearly even, and a shadow (linear scale s) is still a
scale (about s^(1/2.2)) since sRGB is close to a power law. Each channel is divided by its own σ
(:func:`~station.subject.hull.background.noise_sigma_codes`, from a frame against its plate every
:data:`NOISE_REFRESH_FRAMES` unless ``noise_codes`` fixes it), so the distortions are in noise
units: with k = 4 a background pixel fails the chromaticity test with chance e^(−k²/2) ≈ 3·10⁻⁴.
"""

from __future__ import annotations

import cv2
import numpy as np

from station.subject.hull.background import Foreground, difference_sigma_codes, noise_sigma_codes

__all__ = ["plate_foreground", "plate_model"]

SCORE_SCALE = 80
"""The score :func:`_off_plate` gives a pixel at the threshold's radius (of 255, uint8): its
rounding also sends on pixels up to 3/80 of the radius² inside it, its saturation only pixels
beyond it."""
NOISE_REFRESH_FRAMES = 30
"""The ``plate`` model measures the noise on a camera's first frame and every 30th after (once a
second at 30 fps), not on each: a camera's noise holds while its plate does (one exposure and
gain), and a first frame taken while the exposure settles is forgotten within a second."""


def plate_foreground(
    image: np.ndarray,
    plate: np.ndarray,
    *,
    threshold_sigmas: float,
    shadow_ratio: float,
    noise_codes: float | np.ndarray | None,
) -> np.ndarray:
    """Where ``image`` is not ``plate`` or its shadow (Horprasert et al. 1999), bool (H, W).

    Both are uint8 RGB codes of one camera. The distortions are in units of the noise σ per
    channel: ``noise_codes``, one σ for every channel or (3,), or when None
    :func:`~station.subject.hull.background.difference_sigma_codes` of this frame. The knobs mean
    what :class:`~station.subject.hull.silhouettes.SilhouetteSettings` says, and have their
    defaults there.

    A pixel within k σ of its plate, |I − E| ≤ k, is background at any ``shadow_ratio``: its
    chromaticity distortion |I − αE| is at most |I − E| (αE is the nearest point of the line)
    and α|E| lies within |I − E| of |E|. So the distortions are computed only where
    :func:`_off_plate` finds that |I − E| may exceed k, on the codes' absolute difference: a
    few percent of a frame, the subject and its shadow.
    """
    difference = cv2.absdiff(image, plate)
    sigma = difference_sigma_codes(difference) if noise_codes is None else np.broadcast_to(noise_codes, 3)
    k = np.float32(threshold_sigmas)
    pixels = _off_plate(difference, threshold_sigmas * float(np.min(sigma)))
    foreground = np.zeros(difference.shape[:2], bool)
    if not pixels.size:
        return foreground
    i = np.take(image.reshape(-1, 3), pixels, axis=0).astype(np.float32)
    e = np.take(plate.reshape(-1, 3), pixels, axis=0).astype(np.float32)
    weights = (1.0 / np.square(sigma)).astype(np.float32)  # sums channels in units of σ²
    e_norm = np.sqrt((e * e) @ weights)  # |E|, in σ
    along = ((i * e) @ weights) / np.maximum(e_norm, np.float32(1e-6))  # α|E|
    across_sq = (i * i) @ weights - along * along  # |I − αE|², in σ²
    background = (
        (across_sq <= k * k) & (along >= np.float32(shadow_ratio) * e_norm - k) & (along <= e_norm + k)
    )
    foreground.reshape(-1)[pixels] = ~background
    return foreground


def _off_plate(difference: np.ndarray, radius_codes: float) -> np.ndarray:
    """The flat indices of the pixels whose absolute difference from the plate (uint8 (H, W, 3))
    may lie more than ``radius_codes`` from 0, and every one that does.

    Each code's square, in units of the radius² / :data:`SCORE_SCALE`, rounded down, is summed
    over a pixel's three channels (a 3-wide box filter along the row of bytes, read at each
    pixel's first): the sum falls short of the true one by under 3, so a pixel whose sum is at
    most SCORE_SCALE − 3 lies within the radius."""
    height, width, _ = difference.shape
    squares = np.arange(256.0) ** 2 * (SCORE_SCALE / radius_codes**2)
    table = np.minimum(np.floor(squares), 255).astype(np.uint8)
    scores = cv2.boxFilter(
        cv2.LUT(difference.reshape(height, 3 * width), table), -1, (3, 1), anchor=(0, 0), normalize=False
    )
    return np.flatnonzero(scores[:, ::3] > SCORE_SCALE - 3)


class _Plate:
    """One camera's ``plate`` model: :func:`plate_foreground` against its plate, with the noise σ
    measured on the first frame and again every :data:`NOISE_REFRESH_FRAMES` (unless fixed)."""

    def __init__(
        self, plate: np.ndarray, threshold_sigmas: float, shadow_ratio: float, noise_codes: float | None
    ) -> None:
        self.plate = plate
        self.threshold_sigmas, self.shadow_ratio = threshold_sigmas, shadow_ratio
        self.fixed = noise_codes is not None
        self.sigma = np.full(3, noise_codes if noise_codes is not None else np.nan)
        self.frames = 0

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if not self.fixed and self.frames % NOISE_REFRESH_FRAMES == 0:
            self.sigma = noise_sigma_codes(image, self.plate)
        self.frames += 1
        return plate_foreground(
            image,
            self.plate,
            threshold_sigmas=self.threshold_sigmas,
            shadow_ratio=self.shadow_ratio,
            noise_codes=self.sigma,
        )


def plate_model(
    plate: np.ndarray,
    *,
    threshold_sigmas: float,
    shadow_ratio: float,
    noise_codes: float | None,
) -> Foreground:
    """The ``plate`` method's model of one camera: :func:`plate_foreground` against ``plate``."""
    return _Plate(plate, threshold_sigmas, shadow_ratio, noise_codes)
