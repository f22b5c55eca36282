"""Reduce an environment map to point lights (the paper's §3.2): the lights stage.

Every sampler conserves energy: the lights' total power (:class:`station.core.lightset.LightSet`)
equals the map's integral, summed in float64.

Samplers (:data:`station.lighting.sampling.SAMPLERS`): ``latlong`` (the paper's method b),
``rings`` (its method c), ``median-cut`` and ``variance-min``.

Coherence (``coherent``, :mod:`station.lighting.coherent`): a stage called map after map keeps
the cut samplers' partition between calls and mends it, so the lights do not jump with the
camera's noise; the partition is kept per (map size, method, count) and starts afresh when
one of them changes. The lat-long grid and the rings are fixed grids already.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.lightset import MAX_LIGHTS, LightSet
from station.core.material import Material
from station.core.products import EnvironmentMap
from station.lighting.coherent import (
    RECUT_SHARE,
    RESPLIT_FACTOR,
    CoherentCut,
    CutUpdate,
    check_recut_share,
    check_resplit_factor,
)
from station.lighting.culling import CULL_THRESHOLD, check_cull_threshold, cull_lights
from station.lighting.irradiance import IrradiancePrefilter
from station.lighting.sampling import CUTS, SAMPLERS
from station.lighting.sampling_tables import Workspace
from station.lighting.sh9 import sh9_coefficients

__all__ = ["LightsSettings", "LightsStage"]


@dataclass(frozen=True)
class LightsSettings:
    """``[lights]``: how the map becomes lights, and when a new probe keeps the old ones."""

    method: str = "median-cut"
    """One of :data:`~station.lighting.sampling.SAMPLERS`: 128 median-cut lights gave 0.35%
    irradiance error in 2.0 ms against the lat-long grid's 0.57% in 2.4 ms (``station bench lights``).
    The default diffuse path no longer sums them (the irradiance map, see
    :class:`~station.subject.relight.RelightSettings`): they light the point-light paths,
    the culling and the walls' view of the lights."""
    count: int = 128
    """How many lights the map is cut into."""
    cull_threshold: float = CULL_THRESHOLD
    """A light whose largest contribution is under this share of the mean total folds into the
    ambient term."""
    reuse_threshold: float = 0.03
    """A probe that changed less than this (:func:`station.loop.pipeline.probe_change`) keeps its lights."""
    coherent: bool = True
    """Keep the median-cut or variance-min regions from map to map, re-splitting only those whose error
    grew (:mod:`station.lighting.coherent`): on the sky with 3% noise per texel, the map-to-map change
    of median cut's error fell from 0.14% to 0.005% of the irradiance and from 2.0% to 0.035% of a
    Phong lobe (n = 20), at 0.30% irradiance error against fresh cuts' 0.36%, in 1.0 ms against 2.4."""
    resplit_factor: float = RESPLIT_FACTOR
    """With ``coherent``, a region whose error grew beyond this factor of its error when made (at least
    the partition's mean) is re-split, paired with the cheapest merge of two neighbours."""
    recut_share: float = RECUT_SHARE
    """With ``coherent``, a map that makes more than this share of the regions (or of their summed
    error) bad is cut afresh."""

    def __post_init__(self) -> None:
        SAMPLERS.check(self.method)
        if not 1 <= self.count <= MAX_LIGHTS:
            raise StationError(f"light count {self.count} must be between 1 and {MAX_LIGHTS}")
        check_cull_threshold(self.cull_threshold)
        if not (np.isfinite(self.reuse_threshold) and self.reuse_threshold >= 0):
            raise StationError(f"reuse threshold {self.reuse_threshold} must be finite and not negative")
        if not isinstance(self.coherent, bool):
            raise StationError(f"coherent {self.coherent!r} must be true or false")
        check_resplit_factor(self.resplit_factor)
        check_recut_share(self.recut_share)


class LightsStage:
    """EnvironmentMap → :class:`LightSet` by the settings' sampler, optionally with the map's
    SH9 coefficients (``sh9``) and its irradiance map (``irradiance``), and culled for a material
    (:func:`station.lighting.culling.cull_lights`; ``point_specular`` when the lights also carry
    the specular term). It makes exactly the settings' count of lights, or refuses (a map
    with fewer texels than lights) with a sentence saying why."""

    name = "lights"

    def __init__(
        self,
        settings: LightsSettings | None = None,
        material: Material | None = None,
        *,
        sh9: bool = False,
        point_specular: bool = False,
        irradiance: bool = False,
    ) -> None:
        self.settings = settings or LightsSettings()
        self.material = material
        self.sh9 = sh9
        self.point_specular = point_specular
        self.irradiance = irradiance
        self.workspace: Workspace | None = None
        self.coherence: CoherentCut | None = None
        """The partition kept between maps (``coherent`` cut samplers only), for its map size."""
        self._prefilter: IrradiancePrefilter | None = None

    def __call__(self, env: EnvironmentMap) -> LightSet:
        height, width = env.solid_angle_sr.shape
        if self.workspace is None or self.workspace.shape != (height, width):
            self.workspace = Workspace(width, height)
        s = self.settings
        if s.count > height * width:
            raise StationError(
                f"{s.count} lights cannot come from a {width}×{height} map: each light is a region "
                f"of at least one texel, so at most {height * width}"
            )
        if s.coherent and s.method in CUTS:
            coherence = self._coherence(s)
            directions, power, solid = coherence(env.radiance, env.solid_angle_sr, self.workspace)
        else:
            self.coherence = None  # a fixed grid, or coherence off: nothing is kept
            directions, power, solid = SAMPLERS.call(
                s.method, env.radiance, env.solid_angle_sr, s.count, workspace=self.workspace
            )
        if len(directions) != s.count:
            raise StationError(
                f"{s.method} made {len(directions)} lights, not {s.count}: some of its regions hold no "
                f"texel of the {width}×{height} map; ask for fewer lights or a larger map"
            )
        sh9 = sh9_coefficients(env.radiance, env.solid_angle_sr) if self.sh9 else None
        lights = LightSet(
            directions, power, solid, sequence=env.sequence, sh9=sh9, irradiance=self._irradiance(env)
        )
        if self.material is None:
            return lights
        return cull_lights(lights, self.material, s.cull_threshold, point_specular=self.point_specular)

    @property
    def last_update(self) -> CutUpdate | None:
        """What the last map did to the kept partition (None: no coherent cut ran yet)."""
        return None if self.coherence is None else self.coherence.last

    def _coherence(self, s: LightsSettings) -> CoherentCut:
        """The kept partition for the settings' method and count (a new map size resets it in the cut)."""
        c = self.coherence
        if (
            c is None
            or (c.method, c.count) != (s.method, s.count)
            or (c.resplit_factor, c.recut_share) != (s.resplit_factor, s.recut_share)
        ):
            c = self.coherence = CoherentCut(s.method, s.count, s.resplit_factor, s.recut_share)
        return c

    def _irradiance(self, env: EnvironmentMap) -> np.ndarray | None:
        """The map's irradiance map when asked for; the prefilter is kept per map size."""
        if not self.irradiance:
            return None
        height, width = env.solid_angle_sr.shape
        if self._prefilter is None or self._prefilter.env_shape != (height, width):
            self._prefilter = IrradiancePrefilter(width, height)
        return self._prefilter(env.radiance)
