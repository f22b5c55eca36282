"""Relight the subject with the Phong model of the paper's eq. 4, under Site A's lights.

    I = texture · ( k_a I_a + Σ_i P_i (k_d max(0, L_i·N) + k_s max(0, R_i·V)^n) / (r_i + k) )

P_i is a light's RGB power (∫ L dΩ, see :mod:`station.lighting.lights`) and I_a = π · the
light set's ambient radiance. Lights are distant, so r_i = 0 and the attenuation is the
constant 1/k (``attenuation_k``, default 1). V points from the surface to the subject
camera, per pixel (``view="perspective"``), or along the optical axis for all pixels
(``view="orthographic"``: cheaper, and close when the subject is small against its
distance); R_i reflects L_i about N. With k_d = 1/π a white Lambertian surface
returns radiance E/π. Lights are turned from the probe's world frame into the subject
camera's frame by ``rotation`` (default: the two frames coincide).

Two terms have a second path, chosen per call:
- specular: given a :class:`~station.lighting.specular.SpecularMap` (the default in the pipeline),
  Σ_i P_i max(0, R_i·V)^n becomes the map's lobe integral along V reflected about N,
  which holds sharp lobes that a hundred point lights cannot (DESIGN.md: 17% at n = 50);
- diffuse: ``diffuse="sh9"`` takes Σ_i P_i max(0, L_i·N) + π·ambient from the light set's
  nine SH coefficients (the whole map, so the ambient that culling folded is not added again).

Only pixels with a valid normal are shaded; the others are 0 and masked.
This numpy version is the float64 reference; the OpenCL kernels replace it for speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.lighting.sh9 import sh9_irradiance
from station.lighting.specular import SpecularMap
from station.subject.normals import NormalMap

__all__ = ["DIFFUSE_PATHS", "VIEW_MODELS", "RelightStage", "RelitFrame", "phong"]


@dataclass(frozen=True)
class RelitFrame:
    """Linear relit radiance (H, W, 3) float32, 0 outside ``mask``."""

    linear_rgb: np.ndarray
    mask: np.ndarray
    sequence: int
    timestamp_s: float


DIFFUSE_PATHS = ("lights", "sh9")
VIEW_MODELS = ("perspective", "orthographic")
ORTHOGRAPHIC_VIEW = np.array([0.0, 0.0, 1.0])
"""The view vector of every pixel for an orthographic camera: back along the optical axis
(the camera looks along −z, see :meth:`station.core.frames.Intrinsics.back_project`)."""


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
    """Eq. 4 at M pixels: unit normals and view vectors (M, 3), albedo (M, 3) → radiance (M, 3)."""
    directions = lights.directions @ rotation.T
    cos_nl = normals @ directions.T
    if diffuse == "sh9":
        if lights.sh9 is None:
            raise StationError("the SH9 diffuse path needs a light set made with its SH9 coefficients")
        light = material.kd * sh9_irradiance(lights.sh9, normals @ rotation)
    else:
        light = material.kd * (np.maximum(cos_nl, 0.0) @ lights.power_rgb)
        light = light + material.ka * np.pi * lights.ambient_rgb * material.attenuation_k
    if material.ks > 0:
        cos_nv = np.sum(normals * view, axis=-1, keepdims=True)
        if specular_map is not None:
            reflected = 2.0 * cos_nv * normals - view
            light = light + material.ks * specular_map.lobe_integral(reflected @ rotation)
        else:
            # R·V = 2 (N·L)(N·V) − L·V, without forming R.
            cos_rv = 2.0 * cos_nl * cos_nv - view @ directions.T
            # No lobe behind the surface, even at n = 0 (where max(0, R·V)^0 = 1 in front).
            lobe = np.where(cos_nl > 0, np.maximum(cos_rv, 0.0) ** material.shininess, 0.0)
            light = light + material.ks * (lobe @ lights.power_rgb)
    return albedo * (light / material.attenuation_k)


class RelightStage:
    """(SubjectFrame, NormalMap, LightSet[, SpecularMap]) → :class:`RelitFrame`, on OpenCL
    (``kernels/relight.cl``, float32, built for the scene's terms) or in the float64 reference."""

    name = "relight"

    def __init__(
        self,
        material: Material | None = None,
        rotation: np.ndarray | None = None,
        *,
        diffuse: str = "lights",
        backend: str = "numpy",
        view: str = "perspective",
    ) -> None:
        if diffuse not in DIFFUSE_PATHS:
            raise StationError(f"diffuse path {diffuse!r} is not one of {', '.join(DIFFUSE_PATHS)}")
        if view not in VIEW_MODELS:
            raise StationError(f"view model {view!r} is not one of {', '.join(VIEW_MODELS)}")
        self.view = view
        if backend not in ("opencl", "numpy"):
            raise StationError(f"unknown relight backend {backend!r}; choose opencl or numpy")
        self.diffuse = diffuse
        self.backend = backend
        self.material = material or Material()
        self.rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        if self.rotation.shape != (3, 3) or not np.allclose(
            self.rotation @ self.rotation.T, np.eye(3), atol=1e-6
        ):
            raise StationError("the probe-to-subject rotation must be a 3×3 rotation matrix")
        self._kernels: dict[tuple[str, int], object] = {}

    def __call__(
        self, frame: SubjectFrame, normals: NormalMap, lights: LightSet, specular: SpecularMap | None = None
    ) -> RelitFrame:
        if self.diffuse == "sh9" and lights.sh9 is None:
            raise StationError("the SH9 diffuse path needs a light set made with its SH9 coefficients")
        mask = normals.valid
        where = np.flatnonzero(mask)

        def gather(image: np.ndarray) -> np.ndarray:
            return np.take(image.reshape(-1, 3), where, axis=0)

        if self.backend == "opencl":
            kernel = self._kernel(specular)
            view = None  # only the specular term looks at the view vector
            if kernel.uses_view:
                points = gather(normals.points_m)
                view = points * (-1.0 / np.sqrt(np.einsum("ij,ij->i", points, points)))[:, None]
            shaded = kernel(
                gather(normals.normals), view, gather(frame.texture_rgb), lights, self.rotation, specular
            )
        else:
            if self.view == "perspective":
                points = gather(normals.points_m).astype(np.float64)
                view = -points / np.linalg.norm(points, axis=-1, keepdims=True)
            else:
                view = np.broadcast_to(ORTHOGRAPHIC_VIEW, (len(where), 3))
            n, albedo = (
                gather(normals.normals).astype(np.float64),
                gather(frame.texture_rgb).astype(np.float64),
            )
            shaded = phong(
                n,
                view,
                albedo,
                lights,
                self.material,
                self.rotation,
                specular_map=specular,
                diffuse=self.diffuse,
            )
        if not np.all(np.isfinite(shaded)):
            raise StationError("relighting produced NaN or inf; check the lights and material")
        out = np.zeros((*mask.shape, 3), dtype=np.float32)
        out.reshape(-1, 3)[where] = shaded
        return RelitFrame(linear_rgb=out, mask=mask, sequence=frame.sequence, timestamp_s=frame.timestamp_s)

    def _kernel(self, specular: SpecularMap | None):
        """The kernel built for this material and paths (the map's height is a build option)."""
        path = "prefiltered" if specular is not None else "lights"
        key = (path, 0 if specular is None else specular.radiance.shape[0])
        if key not in self._kernels:
            from station.kernels.relight import RelightKernel

            self._kernels[key] = RelightKernel(
                self.material,
                diffuse=self.diffuse,
                specular=path,
                texture=True,
                map_height=key[1],
                per_pixel_view=self.view == "perspective",
            )
        return self._kernels[key]
