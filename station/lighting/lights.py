"""Reduce an environment map to point lights (the paper's §3.2): the lights stage.

Every sampler conserves energy: the lights' total power (:class:`station.core.lightset.LightSet`)
equals the map's integral, summed in float64.

Samplers (``SAMPLERS``, implemented in :mod:`station.lighting.sampling`): ``latlong`` (the
paper's method b), ``rings`` (its method c), ``median-cut`` and ``variance-min``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.material import Material
from station.lighting.culling import CULL_THRESHOLD, cull_lights
from station.lighting.sampling import Workspace, latlong_grid, median_cut, rings, variance_min
from station.lighting.sh9 import sh9_coefficients
from station.probe.unwrap import EnvironmentMap

__all__ = ["SAMPLERS", "LightsStage"]

SAMPLERS: dict[str, Callable[[np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
    "latlong": latlong_grid,
    "rings": rings,
    "median-cut": median_cut,
    "variance-min": variance_min,
}
"""Light samplers by name (see :mod:`station.lighting.sampling`); the CLI, report and tests read these keys."""


class LightsStage:
    """EnvironmentMap → :class:`LightSet` with one of :data:`SAMPLERS`, optionally with the
    map's SH9 coefficients and culled for a material (:func:`station.lighting.culling.cull_lights`)."""

    name = "lights"

    def __init__(
        self,
        method: str = "latlong",
        count: int = 144,
        *,
        sh9: bool = False,
        material: Material | None = None,
        cull_threshold: float = CULL_THRESHOLD,
        point_specular: bool = False,
    ) -> None:
        if method not in SAMPLERS:
            raise StationError(f"unknown light sampler {method!r}; choose one of {', '.join(SAMPLERS)}")
        if not 1 <= count <= 100_000:
            raise StationError(f"light count {count} must be between 1 and 100000")
        self.sampler = SAMPLERS[method]
        self.workspace: Workspace | None = None
        self.count = count
        self.sh9 = sh9
        self.material = material
        self.cull_threshold = cull_threshold
        self.point_specular = point_specular

    def __call__(self, env: EnvironmentMap) -> LightSet:
        if not np.all(np.isfinite(env.radiance)):
            raise StationError("the environment map holds NaN or inf radiance")
        height, width = env.solid_angle_sr.shape
        if self.workspace is None or self.workspace.shape != (height, width):
            self.workspace = Workspace(width, height)
        if self.sampler in (median_cut, variance_min):
            directions, power, solid = self.sampler(
                env.radiance, env.solid_angle_sr, self.count, self.workspace
            )
        else:
            directions, power, solid = self.sampler(env.radiance, env.solid_angle_sr, self.count)
        sh9 = sh9_coefficients(env.radiance, env.solid_angle_sr) if self.sh9 else None
        lights = LightSet(directions, power, solid, sequence=env.sequence, sh9=sh9)
        if self.material is None:
            return lights
        return cull_lights(lights, self.material, self.cull_threshold, point_specular=self.point_specular)
