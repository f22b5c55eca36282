"""The light-set format: distant point lights plus ambient, the output of light sampling.

A light is a unit direction (world frame), an RGB power ∫ L dΩ over its region and the
region's solid angle. Irradiance from a light set is E(n) = Σ power · max(0, n·d), plus
π · ambient. A set may also carry the map's SH9 coefficients and its irradiance map (the
diffuse paths that read the whole map rather than the lights). A set is saved as JSON with
a ``format`` name and ``version``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from station.core.errors import StationError
from station.core.formats import load_versioned, save_versioned

__all__ = ["FORMAT", "VERSION", "LightSet", "irradiance"]

FORMAT = "station-lights"
VERSION = 1


@dataclass(frozen=True)
class LightSet:
    """Distant point lights plus an ambient radiance, all in the probe's world frame."""

    directions: np.ndarray
    power_rgb: np.ndarray
    solid_angle_sr: np.ndarray
    ambient_rgb: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sequence: int = 0
    sampled: int = 0
    """How many lights the sampler made before culling (0: not culled)."""
    sh9: np.ndarray | None = None
    """The map's nine SH coefficients (9, 3) for the SH9 diffuse path, when asked for."""
    irradiance: np.ndarray | None = None
    """The map's irradiance E(ω) as a lat-long map (h, 2h, 3) float32, for the irradiance
    diffuse path (:mod:`station.lighting.irradiance`), when asked for."""

    @property
    def count(self) -> int:
        return len(self.directions)

    @property
    def sampled_count(self) -> int:
        """Lights the sampler made, before culling kept :attr:`count` of them."""
        return self.sampled or self.count

    def save(self, path: str | Path) -> None:
        data = {
            "directions": self.directions.tolist(),
            "power_rgb": self.power_rgb.tolist(),
            "solid_angle_sr": self.solid_angle_sr.tolist(),
            "ambient_rgb": list(map(float, self.ambient_rgb)),
            "sampled": self.sampled,
        }
        if self.sh9 is not None:
            data["sh9"] = self.sh9.tolist()
        if self.irradiance is not None:
            data["irradiance"] = self.irradiance.tolist()
        save_versioned(path, FORMAT, VERSION, data)

    @classmethod
    def load(cls, path: str | Path) -> LightSet:
        data = load_versioned(path, FORMAT, VERSION, "light set")
        try:
            sh9 = np.asarray(data["sh9"], float) if "sh9" in data else None
            if sh9 is not None and sh9.shape != (9, 3):
                raise ValueError("sh9")
            irr = np.asarray(data["irradiance"], np.float32) if "irradiance" in data else None
            if irr is not None and not _is_latlong(irr):
                raise ValueError("irradiance")
            return cls(
                np.asarray(data["directions"], float),
                np.asarray(data["power_rgb"], float),
                np.asarray(data["solid_angle_sr"], float),
                np.asarray(data["ambient_rgb"], float),
                sampled=int(data.get("sampled", 0)),
                sh9=sh9,
                irradiance=irr,
            )
        except (KeyError, TypeError, ValueError, AttributeError):
            raise StationError(f"light set {path} is not valid") from None


def _is_latlong(image: np.ndarray) -> bool:
    """Whether an array is a finite RGB lat-long map (h ≥ 2, 2h, 3)."""
    shape = image.shape
    return (
        len(shape) == 3
        and shape[0] >= 2
        and shape[1:] == (2 * shape[0], 3)
        and bool(np.isfinite(image).all())
    )


def irradiance(lights: LightSet, normals: np.ndarray) -> np.ndarray:
    """Irradiance E(n) (…, 3) at unit normals (…, 3) in the lights' frame."""
    cosines = np.maximum(normals @ lights.directions.T, 0.0)
    return cosines @ lights.power_rgb + np.pi * lights.ambient_rgb
