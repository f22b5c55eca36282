"""The Python side of ``relight.cl``: packing the subject's pixels and the lights, and the call.

Its float64 numpy twin is :func:`station.stages.relight.phong`. A program is built per
scene (paths, exponent, texture, map height) and cached by the runtime, so what a scene
does not use is compiled out; the build time is in the runtime's ``build_ms``.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from kernels.runtime import runtime
from station.lightset import LightSet
from station.material import Material
from station.sh9 import COSINE_LOBE
from station.specular import SpecularMap

__all__ = ["RelightKernel"]

LANES = 8
"""Pixels per work-item (the kernel's float vector width; 16 measured no faster here, within
this machine's noise)."""
WORK_GROUP = 32
BLOCK = 256
"""Lights per partial sum in the kernel's light loop."""
LOBE_FLOOR = 1e-7
"""A point light's Phong lobe under this is skipped for a group of eight pixels."""


class RelightKernel:
    """Eq. 4 at compacted pixels for one material and choice of paths."""

    def __init__(
        self, material: Material, *, diffuse: str, specular: str, texture: bool, map_height: int = 0
    ) -> None:
        self.rt = runtime()
        self.material = material
        self.diffuse = {"none": 0, "lights": 1, "sh9": 2}[diffuse if material.kd > 0 else "none"]
        self.specular = {"none": 0, "lights": 1, "prefiltered": 2}[specular if material.ks > 0 else "none"]
        self.uses_view = self.specular != 0
        n = material.shininess
        exponent = int(n) if float(n).is_integer() else -1
        options = [
            f"-DDIFFUSE={self.diffuse}",
            f"-DSPECULAR={self.specular}",
            f"-DEXPONENT={exponent}",
            f"-DSHININESS={float(n)!r}f",
            f"-DTEXTURE={int(texture)}",
            f"-DMAP_H={max(map_height, 2)}",
            f"-DSPECULAR_SCALE={material.ks * 2 * np.pi / (n + 1) / material.attenuation_k!r}f",
            f"-DLOBE_CUTOFF={LOBE_FLOOR ** (1.0 / n) if n > 0 else -1.0!r}f",
            f"-DBLOCK={BLOCK}",
            f"-DLANES={LANES}",
            "-cl-denorms-are-zero",
        ]
        self.options = tuple(options)
        self.kernel = cl.Kernel(self.rt.program("relight.cl", self.options), "relight")
        self._map_key: object = None
        self._map_buf = cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY, 16)
        self._capacity = 0
        self._lights_key: object = None

    def _light_table(self, lights: LightSet, rotation: np.ndarray) -> np.ndarray:
        m = self.material
        table = np.zeros((max(lights.count, 1), 9), np.float32)
        table[: lights.count, 0:3] = lights.directions @ rotation.T
        table[: lights.count, 3:6] = lights.power_rgb * (m.kd / m.attenuation_k)
        table[: lights.count, 6:9] = lights.power_rgb * (m.ks / m.attenuation_k)
        return table

    def _extra(self, lights: LightSet, rotation: np.ndarray) -> np.ndarray:
        m = self.material
        extra = np.zeros(3 + 27 + 9, np.float32)
        if self.diffuse != 2:
            extra[0:3] = m.ka * np.pi * lights.ambient_rgb
        elif lights.sh9 is not None:
            extra[3:30] = (lights.sh9 * COSINE_LOBE[:, None] * (m.kd / m.attenuation_k)).reshape(-1)
        extra[30:39] = rotation.reshape(-1)
        return extra

    def __call__(
        self,
        normals: np.ndarray,
        views: np.ndarray | None,
        albedo: np.ndarray,
        lights: LightSet,
        rotation: np.ndarray,
        specular_map: SpecularMap | None = None,
    ) -> np.ndarray:
        """Radiance (M, 3) float32 at M pixels from their normals, view vectors and albedo (M, 3).

        ``views`` may be None when the specular term is compiled out (nothing reads it then).
        """
        count = len(normals)
        padded = -(-count // LANES) * LANES
        if padded == 0:
            return np.zeros((0, 3), np.float32)
        planes = np.zeros((9, padded), np.float32)
        planes[0:3, :count] = normals.T
        if views is not None:
            planes[3:6, :count] = views.T
        planes[6:9, :count] = albedo.T
        ctx, q, mf = self.rt.context, self.rt.queue, cl.mem_flags
        if self._capacity < padded:  # the subject's pixel buffers grow, and are kept
            self._capacity = padded + padded // 4
            self._pixels_buf = cl.Buffer(ctx, mf.READ_ONLY, 9 * self._capacity * 4)
            self._out_buf = cl.Buffer(ctx, mf.WRITE_ONLY, 3 * self._capacity * 4)
        cl.enqueue_copy(q, self._pixels_buf, planes)
        if self._lights_key != (id(lights), rotation.tobytes()):  # lights change per probe, not frame
            self._lights_buf = cl.Buffer(
                ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self._light_table(lights, rotation)
            )
            self._extra_buf = cl.Buffer(
                ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self._extra(lights, rotation)
            )
            self._lights_key = (id(lights), rotation.tobytes())
            self._lights = lights  # keeps id() unique while the key is held
        if self.specular == 2:
            if specular_map is None:
                raise ValueError("the prefiltered specular path needs a specular map")
            if self._map_key is not specular_map:
                data = np.ascontiguousarray(specular_map.radiance, np.float32)
                self._map_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=data)
                self._map_key = specular_map
        out = np.empty((3, padded), np.float32)
        groups = padded // LANES
        self.kernel(
            q,
            (-(-groups // WORK_GROUP) * WORK_GROUP,),
            (WORK_GROUP,),
            np.int32(padded),
            self._pixels_buf,
            self._lights_buf,
            np.int32(lights.count),
            self._extra_buf,
            self._map_buf,
            self._out_buf,
        )
        cl.enqueue_copy(q, out, self._out_buf)
        q.finish()
        return out[:, :count].T
