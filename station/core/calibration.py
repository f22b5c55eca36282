"""The camera calibration file, ``calib.json``: inverse response tables and mirror-ball geometry.

Format (``format`` "station-calibration", ``version`` 2)::

    {"format": ..., "version": 2, "source": "how it was made", "method": "debevec",
     "camera_id": "...", "date": "ISO 8601", "latency_frames": 1 or null,
     "quality": {"residual_stops": [r, g, b], "monotonic": [...], "constrained_codes": [[lo, hi], ...], ...},
     "noise": {"full_well_e": N, "read_noise_e": s}                    # a sensor model, or
              or {"relative_variance": [[v_r, v_g, v_b], ...]}          # per code (-1: unmeasured)
              or null,                                                  # unknown
     "response": {"bit_depth": 10, "inverse": [[x_r, x_g, x_b], ...]},   # one row per code
     "ball": {"centre_m": [x, y, z], "radius_m": R} or null,              # camera frame
     "intrinsics": {"fx": ..., "fy": ..., "cx": ..., "cy": ..., "width": ..., "height": ...} or null}

Pixel coordinates (``cx``, ``cy``, the ball's outline in ``quality``) follow OpenCV: the
centre of pixel (i, j) is at (i, j).

``inverse[code]`` is the exposure (radiance × seconds, in relative radiance units) that
produced ``code``, per channel; radiance follows by dividing by exposure time and gain.
Without a grey patch the channels share one scale at mid grey (:func:`reference_exposure`):
equal codes there mean equal exposure, the camera's own white balance.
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
    "REFERENCE_BAND",
    "SATURATION_FRACTION",
    "VERSION",
    "Calibration",
    "CodeNoise",
    "InverseResponse",
    "Noise",
    "NoiseModel",
    "reference_exposure",
    "saturation_code",
]

FORMAT = "station-calibration"
VERSION = 2
"""2: pixel centres at integers (OpenCV) and the camera's balance at mid grey; version 1's
intrinsics and ball were half a pixel off and its balance was set at each channel's clip."""


SATURATION_FRACTION = 0.99
"""Codes at or above this fraction of full scale count as clipped, in fitting and merging alike."""


def saturation_code(bit_depth: int) -> int:
    """The lowest code of a ``bit_depth``-bit camera that counts as clipped."""
    return int(np.ceil(SATURATION_FRACTION * ((1 << bit_depth) - 1)))


REFERENCE_BAND = (0.4, 0.6)
"""The mid codes, as fractions of full scale, at which the channels are put on one scale."""


def reference_exposure(table: np.ndarray) -> np.ndarray:
    """Per channel, the geometric mean exposure over the :data:`REFERENCE_BAND` codes of ``table``.

    Equal values across channels are the camera's own white balance: equal codes at mid
    grey mean equal exposure, Debevec–Malik's g(z_mid) = 0 per channel, averaged over a
    band so that a fitted curve's local wiggle at one code does not tint the image.
    """
    max_code = len(table) - 1
    lo, hi = (round(f * max_code) for f in REFERENCE_BAND)
    band = table[lo : hi + 1]
    if np.any(band <= 0):
        raise StationError(
            f"the response gives no exposure at mid codes {lo}-{hi}; it cannot set the balance"
        )
    return np.exp(np.log(band).mean(axis=0))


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

    The defaults are an assumption, not a measurement: they set the merge's noise floor
    where nothing measured the camera, never its weights.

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


@dataclass(frozen=True, eq=False)
class CodeNoise:
    """Noise measured per code rather than modelled: the relative variance of one frame's exposure
    estimate at every code and channel (2**bits, 3); inf where the code was never measured
    (it then carries no weight). Made by :func:`station.hdr.noise.noise_from_bracket`."""

    relative_variance: np.ndarray

    def __post_init__(self) -> None:
        v = self.relative_variance
        if v.ndim != 2 or v.shape[1] != 3 or np.isnan(v).any() or (v <= 0).any():
            raise StationError(
                "a per-code noise table needs (codes, 3) positive variances, inf where unmeasured"
            )

    def exposure_variance(self, response: InverseResponse) -> np.ndarray:
        """Variance of the exposure value of every code, per channel (2**bits, 3), float64."""
        v = self.relative_variance
        if len(v) != len(response.table):
            raise StationError(f"the noise table has {len(v)} codes but the response {len(response.table)}")
        return np.where(
            np.isinf(v), np.inf, np.maximum(np.where(np.isinf(v), 0.0, v) * response.table**2, 1e-300)
        )

    def to_dict(self) -> dict[str, Any]:
        v = self.relative_variance
        return {"relative_variance": np.where(np.isfinite(v), v, -1.0).tolist()}  # -1: never measured

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CodeNoise:
        v = np.asarray(data["relative_variance"], dtype=np.float64)
        return cls(np.where(v < 0, np.inf, v))


Noise = NoiseModel | CodeNoise
"""What the merge weighs codes by: a sensor model, or a per-code measurement."""


def _noise_to_dict(noise: Noise | None) -> dict[str, Any] | None:
    if isinstance(noise, NoiseModel):
        return {"full_well_e": noise.full_well_e, "read_noise_e": noise.read_noise_e}
    return None if noise is None else noise.to_dict()


def _noise_from_dict(data: dict[str, Any] | None) -> Noise | None:
    if not data:
        return None
    return CodeNoise.from_dict(data) if "relative_variance" in data else NoiseModel(**data)


@dataclass(frozen=True)
class Calibration:
    """Everything the lighting stages need to know about the Site A camera.

    ``quality`` holds what ``station calibrate`` measured (residuals, monotonicity, the
    code range the data constrained); ``ball`` and ``intrinsics`` come from the ball
    calibration and may be absent until it has run. ``noise`` is a photon-transfer model on a
    live camera, a per-code table read off the bracket otherwise, None where unknown.
    """

    response: InverseResponse
    ball: BallGeometry | None = None
    intrinsics: Intrinsics | None = None
    source: str = ""
    noise: Noise | None = None
    method: str = ""
    quality: dict[str, Any] = field(default_factory=dict)
    latency_frames: int | None = None
    camera_id: str = ""
    date: str = ""

    def __post_init__(self) -> None:
        if self.ball is not None and self.intrinsics is not None:
            self.ball.check_in_image(self.intrinsics)

    def save(self, path: str | Path) -> None:
        data = {
            "source": self.source,
            "method": self.method,
            "camera_id": self.camera_id,
            "date": self.date,
            "latency_frames": self.latency_frames,
            "quality": self.quality,
            "noise": _noise_to_dict(self.noise),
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
            noise = _noise_from_dict(data.get("noise"))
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
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise StationError(f"calibration file {path} is missing or has a bad field ({exc})") from None
        except StationError as exc:  # a lens or ball that cannot be: say which file holds it
            raise StationError(f"calibration file {path}: {exc}") from None
