"""Reduce an environment map to point lights (the paper's §3.2), and the light-set format.

A light is a unit direction (world frame), an RGB power ∫ L dΩ over its region and the
region's solid angle. Every sampler conserves energy: the lights' total power equals
the map's integral, summed in float64. Irradiance from a light set is
E(n) = Σ power · max(0, n·d), plus π · ambient.

Samplers (``SAMPLERS``, implemented in :mod:`station.sampling`): ``latlong`` (the
paper's method b), ``rings`` (its method c), ``median-cut`` and ``variance-min``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from station.errors import StationError
from station.imageio import atomic_path
from station.sampling import latlong_grid, median_cut, rings, variance_min
from station.stages.unwrap import EnvironmentMap

__all__ = ["FORMAT", "SAMPLERS", "LightSet", "LightsStage", "irradiance"]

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

    @property
    def count(self) -> int:
        return len(self.directions)

    def save(self, path: str | Path) -> None:
        data = {
            "format": FORMAT,
            "version": VERSION,
            "directions": self.directions.tolist(),
            "power_rgb": self.power_rgb.tolist(),
            "solid_angle_sr": self.solid_angle_sr.tolist(),
            "ambient_rgb": list(map(float, self.ambient_rgb)),
        }
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data))

    @classmethod
    def load(cls, path: str | Path) -> LightSet:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
            if data.get("format") != FORMAT or data.get("version") != VERSION:
                raise StationError(f"{path} is not a version-{VERSION} station light set")
            return cls(
                np.asarray(data["directions"], float),
                np.asarray(data["power_rgb"], float),
                np.asarray(data["solid_angle_sr"], float),
                np.asarray(data["ambient_rgb"], float),
            )
        except FileNotFoundError:
            raise StationError(f"light set {path} does not exist") from None
        except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError):
            raise StationError(f"light set {path} is not valid") from None


def irradiance(lights: LightSet, normals: np.ndarray) -> np.ndarray:
    """Irradiance E(n) (…, 3) at unit normals (…, 3) in the lights' frame."""
    cosines = np.maximum(normals @ lights.directions.T, 0.0)
    return cosines @ lights.power_rgb + np.pi * lights.ambient_rgb


SAMPLERS: dict[str, Callable[[np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
    "latlong": latlong_grid,
    "rings": rings,
    "median-cut": median_cut,
    "variance-min": variance_min,
}
"""Light samplers by name (see :mod:`station.sampling`); the CLI, report and tests read these keys."""


class LightsStage:
    """EnvironmentMap → :class:`LightSet` with one of :data:`SAMPLERS`."""

    name = "lights"

    def __init__(self, method: str = "latlong", count: int = 144) -> None:
        if method not in SAMPLERS:
            raise StationError(f"unknown light sampler {method!r}; choose one of {', '.join(SAMPLERS)}")
        if not 1 <= count <= 100_000:
            raise StationError(f"light count {count} must be between 1 and 100000")
        self.sampler = SAMPLERS[method]
        self.count = count

    def __call__(self, env: EnvironmentMap) -> LightSet:
        if not np.all(np.isfinite(env.radiance)):
            raise StationError("the environment map holds NaN or inf radiance")
        directions, power, solid = self.sampler(env.radiance, env.solid_angle_sr, self.count)
        return LightSet(directions, power, solid, sequence=env.sequence)
