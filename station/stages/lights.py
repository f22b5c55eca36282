"""Reduce an environment map to point lights (the paper's §3.2, method (b)).

A light is a unit direction (world frame), an RGB power ∫ L dΩ over its region and the
region's solid angle. Every sampler conserves energy: the lights' total power equals
the map's integral, summed in float64. Irradiance from a light set is
E(n) = Σ power · max(0, n·d), plus π · ambient.

Samplers (``SAMPLERS``):

- ``latlong``: the paper's latitude–longitude grid, rows × cols ≈ N regions with
  rows = round(√(N/2)) and cols = round(N / rows); even in front, crowded at the poles.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import numpy as np

from station.envmap import latlong_directions
from station.errors import StationError
from station.imageio import atomic_path
from station.stages.unwrap import EnvironmentMap

__all__ = ["FORMAT", "SAMPLERS", "LightSet", "LightsStage", "irradiance", "latlong_grid"]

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


def latlong_grid(env: EnvironmentMap, count: int) -> LightSet:
    """The paper's method (b): one light per cell of a latitude–longitude grid."""
    height, width = env.radiance.shape[:2]
    rows = int(min(max(round(np.sqrt(count / 2.0)), 1), height))
    cols = int(min(max(round(count / rows), 1), width))
    row_edges = np.linspace(0, height, rows + 1).round().astype(int)
    col_edges = np.linspace(0, width, cols + 1).round().astype(int)
    weighted = env.radiance.astype(np.float64) * env.solid_angle_sr[..., None]
    luminance = weighted @ np.array([0.2126, 0.7152, 0.0722])
    dirs = latlong_directions(width, height)
    directions, powers, solids = [], [], []
    for r0, r1 in pairwise(row_edges):
        for c0, c1 in pairwise(col_edges):
            cell = (slice(r0, r1), slice(c0, c1))
            solid = env.solid_angle_sr[cell]
            lum = luminance[cell]
            weights = lum if lum.sum() > 0 else solid
            centre = (dirs[cell] * weights[..., None]).sum(axis=(0, 1))
            norm = np.linalg.norm(centre)
            if norm < 1e-12:  # a polar cell's weighted directions can cancel
                centre = (dirs[cell] * solid[..., None]).sum(axis=(0, 1))
                norm = np.linalg.norm(centre)
            directions.append(centre / norm)
            powers.append(weighted[cell].sum(axis=(0, 1)))
            solids.append(solid.sum())
    return LightSet(np.array(directions), np.array(powers), np.array(solids), sequence=env.sequence)


SAMPLERS: dict[str, Callable[[EnvironmentMap, int], LightSet]] = {"latlong": latlong_grid}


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
        return self.sampler(env, self.count)
