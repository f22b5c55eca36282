"""Drop the lights that a material cannot show, and fold their power into the ambient term.

For a white surface of material (k_d, k_s, n), light i can add at most
c_i = lum(P_i) (k_d + k_s) to a pixel's radiance (normal and view both along the light;
k_s only where the point lights also carry the specular term). The whole light set gives
such a surface a mean radiance over all normals of

    T = k_d Σ lum(P) / 4 + k_s Σ lum(P) / (2 (n + 1)) + k_a π lum(ambient)

(the clamped cosine averages 1/4 over the sphere, the Phong lobe 1/(2(n + 1))). A light
with c_i < threshold · T is dropped. Its power goes to the ambient radiance as P / (4π),
a uniform sky of the same energy, so the mean over normals is kept and only the shape of
its contribution is lost. A sharp, strong highlight (large k_s, large n) makes T small
against c_i and keeps more lights; a diffuse material keeps only the strong ones; with
k_d = 0 and the specular from prefiltered maps, no light is needed at all.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from station.core.colour import LUMINANCE
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.material import Material

__all__ = ["CULL_THRESHOLD", "check_cull_threshold", "cull_lights"]

CULL_THRESHOLD = 0.003
"""On the sky with a sun 1e5× (128 lat-long lights, matte) this kept 77 lights at 0.39%
irradiance nRMSE (0.22% with all 128); 1% kept 48 at 2.5% (``station bench lights``)."""


def check_cull_threshold(threshold: float) -> float:
    """``threshold`` when it lies in [0, 1), else the one-sentence error."""
    if not (np.isfinite(threshold) and 0 <= threshold < 1):
        raise StationError(f"cull threshold {threshold} must lie in [0, 1)")
    return threshold


def cull_lights(
    lights: LightSet, material: Material, threshold: float = CULL_THRESHOLD, *, point_specular: bool = False
) -> LightSet:
    """The lights whose largest possible contribution reaches ``threshold`` of the mean total."""
    if check_cull_threshold(threshold) == 0 or lights.count == 0:
        return lights
    luminous = lights.power_rgb @ LUMINANCE
    specular = material.ks if point_specular else 0.0
    peak = luminous * (material.kd + specular)
    total = (
        material.kd * luminous.sum() / 4.0
        + specular * luminous.sum() / (2.0 * (material.shininess + 1.0))
        + material.ka * np.pi * float(lights.ambient_rgb @ LUMINANCE)
    )
    keep = (peak > 0) & (peak >= threshold * total)
    dropped = lights.power_rgb[~keep].sum(axis=0)
    return replace(
        lights,
        directions=lights.directions[keep],
        power_rgb=lights.power_rgb[keep],
        solid_angle_sr=lights.solid_angle_sr[keep],
        ambient_rgb=lights.ambient_rgb + dropped / (4.0 * np.pi),
        sampled=lights.sampled_count,
    )
