"""The fake mirror-ball camera's sensor and what it knows (:mod:`.fake_camera`).

:class:`FilmicResponse` is the fake's per-channel response curve, with its inverse, its white
balance and the ideal calibration table it implies; :class:`MirrorBallTruth` is the ground truth
a real camera never tells (radiance, geometry, sensor constants) and the noise-free exposure
the sensor model starts from. They live apart from the camera so that its module holds the
camera's options, clock and grab loop, and so that tests and benchmarks that only need the
response do not read through the camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from station.core.calibration import reference_exposure
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry

__all__ = ["FilmicResponse", "MirrorBallTruth"]


@dataclass(frozen=True)
class FilmicResponse:
    """Per-channel camera response y = p + (1 − p) s(1 + a)/(s + a), s = x^(1/g), mapping [0, 1]
    onto [p, 1]: p is a black pedestal (0 for a sensor; Memorial's scans sit at 13–18 of 255,
    where read noise makes codes just above black that no exposure produced)."""

    gamma: tuple[float, float, float] = (2.2, 1.9, 2.5)
    shoulder: tuple[float, float, float] = (0.6, 1.0, 0.4)
    pedestal: float = 0.0

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Code fraction for sensor exposure fraction x (…, 3) in [0, 1]."""
        g = np.asarray(self.gamma, dtype=np.float32)
        a = np.asarray(self.shoulder, dtype=np.float32)
        s = np.power(x, 1.0 / g)
        return np.float32(self.pedestal) + np.float32(1.0 - self.pedestal) * (s * (1.0 + a) / (s + a))

    def inverse(self, y: np.ndarray) -> np.ndarray:
        """Sensor exposure fraction for code fraction y (…, 3) in [0, 1] (0 at or under the
        pedestal); float64."""
        g = np.asarray(self.gamma, dtype=np.float64)
        a = np.asarray(self.shoulder, dtype=np.float64)
        y = np.clip((np.asarray(y, dtype=np.float64) - self.pedestal) / (1.0 - self.pedestal), 0.0, 1.0)
        s = y * a / (1.0 + a - y)
        return np.power(s, g)

    def balance(self, bit_depth: int) -> np.ndarray:
        """Per-channel gain (3,) that gives equal codes at mid grey for equal radiance."""
        codes = np.arange(1 << bit_depth, dtype=np.float64) / ((1 << bit_depth) - 1)
        at_mid = reference_exposure(self.inverse(np.repeat(codes[:, None], 3, axis=1)))
        return at_mid / at_mid[1]

    def inverse_table(self, bit_depth: int) -> np.ndarray:
        """Radiance × seconds per unit sensitivity of every code, shape (2**bit_depth, 3): the
        ideal calibration, with the channels equal at the reference code."""
        codes = np.arange(1 << bit_depth, dtype=np.float64) / ((1 << bit_depth) - 1)
        return self.inverse(np.repeat(codes[:, None], 3, axis=1)) / self.balance(bit_depth)


@dataclass(frozen=True)
class MirrorBallTruth:
    """What the fake knows and a real camera never tells: for tests and the recorded fixture."""

    radiance: np.ndarray
    """Per-pixel radiance seen by the camera (H, W, 3), float32, before any sensor effect (of a
    moving scene: at t = 0, without the occluder)."""
    ball_mask: np.ndarray
    environment: np.ndarray
    """The lat-long environment (of a moving scene: at t = 0)."""
    response: FilmicResponse
    ball: BallGeometry
    intrinsics: Intrinsics
    sensitivity: float
    full_well: float
    read_noise: float
    balance: np.ndarray
    """The camera's white balance: per-channel gain (3,), see :meth:`FilmicResponse.balance`."""

    @cached_property
    def _balanced(self) -> np.ndarray:
        """sensitivity · balance · radiance, once: a frame then costs one multiply by its exposure."""
        return (self.sensitivity * self.balance.astype(np.float32)) * self.radiance

    def exposure_fraction(self, exposure_s: float, radiance: np.ndarray | None = None) -> np.ndarray:
        """Noise-free sensor exposure per pixel (H, W, 3) for ``exposure_s`` of ``radiance``
        (default: :attr:`radiance`): 1.0 is the full well."""
        if radiance is None:
            return np.float32(exposure_s) * self._balanced
        return (np.float32(exposure_s) * (self.sensitivity * self.balance.astype(np.float32))) * radiance
