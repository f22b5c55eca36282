"""The ``mog2`` background model of the silhouettes (:mod:`station.subject.hull.silhouettes`): Zivkovic
2004, "Improved Adaptive Gaussian Mixture Model for Background Subtraction" (ICPR), as
``cv2.createBackgroundSubtractorMOG2``: learned from the plate shown ``mog2_plate_frames`` times,
with every Gaussian's variance starting and floored at the noise σ² of the first frame (OpenCV's
default floor, 4 codes², knows nothing of this camera), then each frame applied with learning rate
0. Its Mahalanobis threshold is ``threshold_sigmas``², and what its shadow test (a darker copy of
the background, down to ``shadow_ratio``) labels shadow is background. Without plates it learns from
the frames themselves, as it was made to (OpenCV's variances, ``MOG2_HISTORY_FRAMES``), so the scene
must start empty.
"""

from __future__ import annotations

import cv2
import numpy as np

from station.subject.hull.background import Foreground, noise_sigma_codes

__all__ = ["mog2_model"]

MOG2_HISTORY_FRAMES = 300
"""With no plate, MOG2 learns from the frames at 1 / (frames seen) down to 1 / 300: a user who
stands still for 10 s at 30 fps starts to fade into the background."""
SHADOW_LABEL = 127
"""What MOG2 writes for a pixel it takes as shadow (foreground is 255)."""


class _Mog2:
    """One camera's MOG2 subtractor: learned from the plate once the first frame gives the noise,
    or, with no plate, from the frames themselves as they come."""

    def __init__(
        self,
        plate: np.ndarray | None,
        threshold_sigmas: float,
        shadow_ratio: float,
        noise_codes: float | None,
        plate_frames: int,
    ) -> None:
        self.plate = plate
        self.noise_codes = noise_codes
        self.plate_frames = plate_frames
        self.subtractor = cv2.createBackgroundSubtractorMOG2(
            history=plate_frames if plate is not None else MOG2_HISTORY_FRAMES,
            varThreshold=threshold_sigmas**2,
            detectShadows=True,
        )
        self.subtractor.setShadowThreshold(shadow_ratio)
        self.learned = False

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if not self.learned:
            self._learn(image)
        rate = 0 if self.plate is not None else -1  # -1: OpenCV's 1 / (frames seen), to its history
        return self.subtractor.apply(image, learningRate=rate) > SHADOW_LABEL

    def _learn(self, image: np.ndarray) -> None:
        self.learned = True
        sigma, plate = self.noise_codes, self.plate
        if sigma is None and plate is not None:
            sigma = float(np.max(noise_sigma_codes(image, plate)))
        if sigma is not None:
            self.subtractor.setVarInit(sigma**2)
            self.subtractor.setVarMin(sigma**2)
        if plate is not None:
            for _ in range(self.plate_frames):
                self.subtractor.apply(plate, learningRate=-1)


def mog2_model(
    plate: np.ndarray | None,
    *,
    threshold_sigmas: float,
    shadow_ratio: float,
    noise_codes: float | None,
    mog2_plate_frames: int,
) -> Foreground:
    """The ``mog2`` method's model of one camera (Zivkovic 2004, OpenCV's MOG2); with no plate
    it learns from the frames."""
    return _Mog2(plate, threshold_sigmas, shadow_ratio, noise_codes, mog2_plate_frames)
