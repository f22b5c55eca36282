"""The paper's eq. 4, the Phong model under Site A's lights, as the float64 reference.

    I = texture · ( k_a I_a + Σ_i P_i (k_d max(0, L_i·N) + k_s max(0, R_i·V)^n) / (r_i + k) )

P_i is a light's RGB power (∫ L dΩ, see :mod:`station.lighting.lights`) and I_a = π · the
light set's ambient radiance. Lights are distant, so r_i = 0 and the attenuation is the
constant 1/k (``attenuation_k``, default 1). V points from the surface to the subject
camera; R_i reflects L_i about N. With k_d = 1/π a white Lambertian surface returns
radiance E/π. Lights are turned from the probe's world frame into the subject camera's
frame by ``rotation``.

Each term has its paths, a registry each:

- :data:`DIFFUSE_PATHS`: ``irradiance`` (the relight stage's default) looks E(N) up in the light set's
  irradiance map (:mod:`station.lighting.irradiance`, the whole map at any light count; a
  set without one, made by hand or loaded from an older lights.json, takes the ``lights``
  path instead: :func:`diffuse_path`); ``lights`` sums the point lights and adds the
  ambient; ``sh9`` takes Σ_i P_i max(0, L_i·N) + π·ambient from the light set's nine SH
  coefficients. The map paths read the whole environment, so the ambient that culling
  folded is not added again;
- :data:`SPECULAR_PATHS`: ``prefiltered`` looks the lobe integral up in a
  :class:`~station.core.products.SpecularMap` along V reflected about N, which holds sharp
  lobes that a hundred point lights cannot (DESIGN.md: 17% at n = 50); ``lights`` sums
  max(0, R_i·V)^n over the point lights.

The OpenCL kernel (:mod:`station.subject.phong_opencl`) is compared against this.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from station.core.envmap import sample_latlong
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import SpecularMap
from station.core.registry import Method, Registry
from station.lighting.sh9 import sh9_irradiance

__all__ = [
    "DIFFUSE_PATHS",
    "ORTHOGRAPHIC_VIEW",
    "SPECULAR_PATHS",
    "VIEW_MODELS",
    "diffuse_path",
    "phong",
    "sh9_of",
]

VIEW_MODELS = ("perspective", "orthographic")
"""V per pixel towards the camera, or one V along the optical axis (cheaper, and close when
the subject is small against its distance)."""
ORTHOGRAPHIC_VIEW = np.array([0.0, 0.0, 1.0])
"""The view vector of every pixel for an orthographic camera: back along the optical axis
(the camera looks along −z, see :meth:`station.core.frames.Intrinsics.back_project`)."""


def diffuse_from_lights(cos_nl: np.ndarray, lights: LightSet, material: Material) -> np.ndarray:
    """k_d Σ_i P_i max(0, L_i·N) + k_a π ambient · k, at the pixels' N·L (M, L)."""
    light = material.kd * (np.maximum(cos_nl, 0.0) @ lights.power_rgb)
    return light + material.ka * np.pi * lights.ambient_rgb * material.attenuation_k


def sh9_of(lights: LightSet) -> np.ndarray:
    """The light set's SH9 coefficients, or the sentence saying the SH9 path cannot use it."""
    if lights.sh9 is None:
        raise StationError("the SH9 diffuse path needs a light set made with its SH9 coefficients")
    return lights.sh9


def diffuse_from_sh9(
    normals: np.ndarray, lights: LightSet, material: Material, rotation: np.ndarray
) -> np.ndarray:
    """k_d E(N) from the light set's SH9 coefficients (Ramamoorthi and Hanrahan 2001)."""
    return material.kd * sh9_irradiance(sh9_of(lights), normals @ rotation)


def diffuse_path(name: str, lights: LightSet) -> str:
    """The diffuse path that runs for a light set: ``irradiance`` needs the set's irradiance
    map and is ``lights`` without one; the others are themselves."""
    return "lights" if name == "irradiance" and lights.irradiance is None else name


def diffuse_from_irradiance(
    normals: np.ndarray, lights: LightSet, material: Material, rotation: np.ndarray
) -> np.ndarray:
    """k_d E(N), E looked up (bilinear) in the light set's irradiance map along N in the probe's frame."""
    assert lights.irradiance is not None  # diffuse_path sends a set without one to the lights
    return material.kd * sample_latlong(lights.irradiance.astype(np.float64), normals @ rotation)


def specular_from_map(
    normals: np.ndarray,
    view: np.ndarray,
    cos_nv: np.ndarray,
    material: Material,
    rotation: np.ndarray,
    specular_map: SpecularMap,
) -> np.ndarray:
    """k_s × the map's lobe integral along V reflected about N."""
    reflected = 2.0 * cos_nv * normals - view
    return material.ks * specular_map.lobe_integral(reflected @ rotation)


def specular_from_lights(
    view: np.ndarray,
    cos_nl: np.ndarray,
    cos_nv: np.ndarray,
    directions: np.ndarray,
    lights: LightSet,
    material: Material,
) -> np.ndarray:
    """k_s Σ_i P_i max(0, R_i·V)^n over the point lights, none behind the surface."""
    # R·V = 2 (N·L)(N·V) − L·V, without forming R.
    cos_rv = 2.0 * cos_nl * cos_nv - view @ directions.T
    # No lobe behind the surface, even at n = 0 (where max(0, R·V)^0 = 1 in front).
    lobe = np.where(cos_nl > 0, np.maximum(cos_rv, 0.0) ** material.shininess, 0.0)
    return material.ks * (lobe @ lights.power_rgb)


DIFFUSE_PATHS: Registry[Callable[..., np.ndarray]] = Registry(
    "diffuse path",
    Method(
        "irradiance",
        diffuse_from_irradiance,
        "an irradiance map, the cosine lobe prefiltered like the Phong map, looked up along N",
    ),
    Method("lights", diffuse_from_lights, "eq. 4's sum over the point lights, plus the ambient term"),
    Method(
        "sh9",
        diffuse_from_sh9,
        "R. Ramamoorthi and P. Hanrahan (2001), An Efficient Representation for Irradiance Environment Maps",
    ),
)
SPECULAR_PATHS: Registry[Callable[..., np.ndarray]] = Registry(
    "specular path",
    Method("prefiltered", specular_from_map, "a prefiltered Phong lobe map looked up along R_V"),
    Method("lights", specular_from_lights, "eq. 4's sum over the point lights"),
)


def phong(
    normals: np.ndarray,
    view: np.ndarray,
    albedo: np.ndarray,
    lights: LightSet,
    material: Material,
    rotation: np.ndarray,
    *,
    specular_map: SpecularMap | None = None,
    diffuse: str = "lights",
) -> np.ndarray:
    """Eq. 4 at M pixels: unit normals and view vectors (M, 3), albedo (M, 3) → radiance (M, 3).

    The specular term takes the ``prefiltered`` path when a ``specular_map`` is given, else
    the ``lights`` path; ``diffuse`` defaults to the paper's point lights, the path that
    needs nothing but the lights (the stage passes its setting, ``irradiance`` by default).
    """
    directions = lights.directions @ rotation.T
    cos_nl = normals @ directions.T
    terms = {
        "normals": normals,
        "view": view,
        "cos_nl": cos_nl,
        "directions": directions,
        "lights": lights,
        "material": material,
        "rotation": rotation,
        "specular_map": specular_map,
    }
    light = DIFFUSE_PATHS.call(diffuse_path(diffuse, lights), **terms)
    if material.ks > 0:
        terms["cos_nv"] = np.sum(normals * view, axis=-1, keepdims=True)
        light = light + SPECULAR_PATHS.call("prefiltered" if specular_map is not None else "lights", **terms)
    return albedo * (light / material.attenuation_k)
