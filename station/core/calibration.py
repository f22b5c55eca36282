"""The camera calibration file, ``calib.json``: inverse response tables and mirror-ball geometry.

Format (``format`` "station-calibration", ``version`` 1)::

    {"format": ..., "version": 1, "source": "how it was made", "method": "debevec",
     "camera_id": "...", "date": "ISO 8601", "latency_frames": 1 or null,
     "quality": {"residual_stops": [r, g, b], "monotonic": [...], "constrained_codes": [[lo, hi], ...], ...},
     "noise": {"full_well_e": N, "read_noise_e": s},
     "response": {"bit_depth": 10, "inverse": [[x_r, x_g, x_b], ...]},   # one row per code
     "ball": {"centre_m": [x, y, z], "radius_m": R} or null,              # camera frame
     "intrinsics": {"fx": ..., "fy": ..., "cx": ..., "cy": ..., "width": ..., "height": ...} or null}

``inverse[code]`` is the exposure (radiance × seconds, in relative radiance units) that
produced ``code``, per channel; radiance follows by dividing by exposure time and gain.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from station.core.errors import StationError
from station.core.formats import load_versioned, save_versioned
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry

__all__ = [
    "FORMAT",
    "SATURATION_FRACTION",
    "VERSION",
    "Calibration",
    "InverseResponse",
    "NoiseModel",
    "saturation_code",
]

FORMAT = "station-calibration"
VERSION = 1


SATURATION_FRACTION = 0.99
"""Codes at or above this fraction of full scale count as clipped, in fitting and merging alike."""


def saturation_code(bit_depth: int) -> int:
    """The lowest code of a ``bit_depth``-bit camera that counts as clipped."""
    return int(np.ceil(SATURATION_FRACTION * ((1 << bit_depth) - 1)))


@dataclass(frozen=True)
class InverseResponse:
    """Exposure (radiance × seconds) per code of a ``bit_depth``-bit camera and channel: (2**bits, 3)."""

    bit_depth: int
    table: np.ndarray

    def __post_init__(self) -> None:
        if self.table.shape != (1 << self.bit_depth, 3):
            raise StationError(
                f"an inverse response for {self.bit_depth}-bit codes needs {1 << self.bit_depth}×3 "
                f"entries, not {self.table.shape}"
            )
        if not np.all(np.isfinite(self.table)) or np.any(self.table < 0):
            raise StationError("inverse response entries must be finite and not negative")
        if np.any(np.diff(self.table, axis=0) < 0):
            raise StationError("inverse response is not monotonic in code")

    @classmethod
    def linear(cls, bit_depth: int) -> InverseResponse:
        codes = np.arange(1 << bit_depth, dtype=np.float64) / ((1 << bit_depth) - 1)
        return cls(bit_depth, np.repeat(codes[:, None], 3, axis=1))


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise in electrons: full-well capacity at the saturation code, and read noise.

    In exposure units (x = the inverse response) the variance of one code's value is
    x · x_sat / N + (σ_read · x_sat / N)² plus quantisation (dx/dz)² / 12, where x_sat is the
    exposure at the top code and N the full well: shot noise, read noise and rounding.
    """

    full_well_e: float = 10000.0
    read_noise_e: float = 5.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.full_well_e) and self.full_well_e > 0):
            raise StationError(f"full well {self.full_well_e} e- must be positive")
        if not (np.isfinite(self.read_noise_e) and self.read_noise_e >= 0):
            raise StationError(f"read noise {self.read_noise_e} e- must not be negative")

    def exposure_variance(self, response: InverseResponse) -> np.ndarray:
        """Variance of the exposure value of every code, per channel (2**bits, 3), float64."""
        x = response.table
        electrons_per_x = self.full_well_e / np.maximum(x[-1], 1e-300)
        shot = x / electrons_per_x
        read = (self.read_noise_e / electrons_per_x) ** 2
        step = np.gradient(x, axis=0)
        return np.maximum(shot + read + step**2 / 12.0, 1e-300)


@dataclass(frozen=True)
class Calibration:
    """Everything the lighting stages need to know about the Site A camera.

    ``quality`` holds what ``station calibrate`` measured (residuals, monotonicity, the
    code range the data constrained); ``ball`` and ``intrinsics`` come from the ball
    calibration and may be absent until it has run.
    """

    response: InverseResponse
    ball: BallGeometry | None = None
    intrinsics: Intrinsics | None = None
    source: str = ""
    noise: NoiseModel = field(default_factory=NoiseModel)
    method: str = ""
    quality: dict[str, Any] = field(default_factory=dict)
    latency_frames: int | None = None
    camera_id: str = ""
    date: str = ""

    def save(self, path: str | Path) -> None:
        data = {
            "source": self.source,
            "method": self.method,
            "camera_id": self.camera_id,
            "date": self.date,
            "latency_frames": self.latency_frames,
            "quality": self.quality,
            "noise": {"full_well_e": self.noise.full_well_e, "read_noise_e": self.noise.read_noise_e},
            "response": {"bit_depth": self.response.bit_depth, "inverse": self.response.table.tolist()},
            "ball": None if self.ball is None else self.ball.to_dict(),
            "intrinsics": None if self.intrinsics is None else self.intrinsics.to_dict(),
        }
        save_versioned(path, FORMAT, VERSION, data)

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        data = load_versioned(path, FORMAT, VERSION, "calibration file")
        try:
            response = InverseResponse(
                int(data["response"]["bit_depth"]), np.asarray(data["response"]["inverse"], dtype=np.float64)
            )
            noise = NoiseModel(**data["noise"]) if data.get("noise") else NoiseModel()
            return cls(
                response=response,
                ball=BallGeometry.from_dict(data["ball"]) if data.get("ball") else None,
                intrinsics=Intrinsics.from_dict(data["intrinsics"]) if data.get("intrinsics") else None,
                source=str(data.get("source", "")),
                noise=noise,
                method=str(data.get("method", "")),
                quality=dict(data.get("quality") or {}),
                latency_frames=data.get("latency_frames"),
                camera_id=str(data.get("camera_id", "")),
                date=str(data.get("date", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StationError(f"calibration file {path} is missing or has a bad field ({exc})") from None
