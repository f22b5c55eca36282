"""Eq. 4 on the OpenCL device: the station's side of ``relight.cl``.

The kernel layer (:mod:`station.kernels.relight`) takes arrays and build options; this
module turns a scene into them: the build options from the material and the paths (a term
the material cannot show is compiled out), the lights rotated into the subject camera's
frame with their powers divided by k, and the ambient, SH9 and rotation constants. The
packed lights (and the light set's irradiance map) stay on the device until the light set
changes. Its float64 twin is
:func:`station.subject.phong.phong`.
"""

from __future__ import annotations

import numpy as np

from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import SpecularMap
from station.kernels.relight import CONSTANTS, LIGHT_FIELDS, RelightBuild, RelightKernel
from station.kernels.runtime import runtime
from station.lighting.irradiance import IRRADIANCE_ROWS
from station.lighting.sh9 import COSINE_LOBE

__all__ = ["OpenClPhong"]


class OpenClPhong:
    """Eq. 4 on the OpenCL device for one material and choice of paths: ``relight.cl`` built
    for the scene (terms the material cannot show compiled out), the lights packed for it in
    the subject camera's frame and kept on the device until the light set changes."""

    def __init__(
        self,
        material: Material,
        *,
        diffuse: str,
        specular: str,
        map_height: int = 0,
        per_pixel_view: bool = True,
        device: str | None = None,
    ) -> None:
        self.material = m = material
        build = RelightBuild(
            diffuse=diffuse if m.kd > 0 else "none",
            specular=specular if m.ks > 0 else "none",
            shininess=m.shininess,
            kd=m.kd,
            ks=m.ks,
            specular_scale=m.ks * 2 * np.pi / (m.shininess + 1) / m.attenuation_k,
            texture=True,
            per_pixel_view=per_pixel_view,
            map_height=map_height,
            irradiance_height=IRRADIANCE_ROWS,
            irradiance_scale=m.kd / m.attenuation_k,
        )
        self.kernel = RelightKernel(runtime(device), build)
        self.uses_view = self.kernel.uses_view
        self._lights_key: tuple[int, bytes] | None = None
        self._lights: LightSet | None = None
        self._map: SpecularMap | None = None

    @property
    def kernel_ms(self) -> float:
        """The last call's kernel time alone, without packing and transfers."""
        return self.kernel.kernel_ms

    def __call__(
        self,
        normals: np.ndarray,
        views: np.ndarray | None,
        albedo: np.ndarray,
        lights: LightSet,
        rotation: np.ndarray,
        specular_map: SpecularMap | None = None,
    ) -> np.ndarray:
        """Radiance (M, 3) float32 at M pixels from their normals, view vectors and albedo (M, 3)."""
        return self.bind(lights, rotation, specular_map)(normals, views, albedo)

    def bind(
        self, lights: LightSet, rotation: np.ndarray, specular_map: SpecularMap | None = None
    ) -> RelightKernel:
        """The kernel with these lights (and maps) on the device, uploaded only when they changed,
        for a call here or for pixels already on the device (:mod:`station.kernels.subject_chain`)."""
        key = (id(lights), rotation.tobytes())
        if self._lights_key != key:  # lights change per probe, not per frame
            self.kernel.set_lights(
                self._light_table(lights, rotation), lights.count, self._constants(lights, rotation)
            )
            if self.kernel.build.diffuse == "irradiance":
                if lights.irradiance is None:
                    raise ValueError("the irradiance diffuse path needs a light set with an irradiance map")
                self.kernel.set_irradiance(lights.irradiance)
            self._lights_key, self._lights = key, lights  # the reference keeps id() unique while held
        if self.kernel.build.specular == "prefiltered":
            if specular_map is None:
                raise ValueError("the prefiltered specular path needs a specular map")
            if specular_map is not self._map:
                self.kernel.set_map(specular_map.radiance)
                self._map = specular_map
        return self.kernel

    def _light_table(self, lights: LightSet, rotation: np.ndarray) -> np.ndarray:
        table = np.zeros((max(lights.count, 1), LIGHT_FIELDS), np.float32)
        table[: lights.count, 0:3] = lights.directions @ rotation.T
        table[: lights.count, 3:6] = lights.power_rgb / self.material.attenuation_k
        return table

    def _constants(self, lights: LightSet, rotation: np.ndarray) -> np.ndarray:
        m = self.material
        constants = np.zeros(CONSTANTS, np.float32)
        if self.kernel.build.diffuse not in ("sh9", "irradiance"):  # those read the whole map
            constants[0:3] = m.ka * np.pi * lights.ambient_rgb
        elif lights.sh9 is not None:
            constants[3:30] = (lights.sh9 * COSINE_LOBE[:, None] * (m.kd / m.attenuation_k)).reshape(-1)
        constants[30:39] = rotation.reshape(-1)
        return constants
