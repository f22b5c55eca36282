"""The Python side of ``relight.cl``: packing the subject's pixels and the lights, and the call.

Its float64 numpy twin is :func:`station.subject.relight.phong`. A program is built per
scene (paths, exponent, texture, map height) and cached by the runtime, so what a scene
does not use is compiled out; the build time is in the runtime's ``build_ms``.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from station.core.lightset import LightSet
from station.core.material import Material
from station.kernels.runtime import runtime
from station.lighting.sh9 import COSINE_LOBE
from station.lighting.specular import SpecularMap

__all__ = ["RelightKernel"]

WORK_GROUP = 16
"""Work-items per group (8 to 32 measured the same here, within noise)."""
BLOCK = 256
"""Lights per partial sum in the kernel's light loop."""


class RelightKernel:
    """Eq. 4 at compacted pixels for one material and choice of paths."""

    def __init__(
        self,
        material: Material,
        *,
        diffuse: str,
        specular: str,
        texture: bool,
        map_height: int = 0,
        per_pixel_view: bool = True,
        lanes: int | None = None,
        work_group: int = WORK_GROUP,
    ) -> None:
        self.rt = runtime()
        self.lanes = lanes or self.rt.device.float_lanes
        self.map_height = map_height
        self.work_group = work_group
        self.material = material
        self.diffuse = {"none": 0, "lights": 1, "sh9": 2}[diffuse if material.kd > 0 else "none"]
        self.specular = {"none": 0, "lights": 1, "prefiltered": 2}[specular if material.ks > 0 else "none"]
        self.uses_view = self.specular != 0 and per_pixel_view
        self.texture = texture
        n = material.shininess
        exponent = int(n) if float(n).is_integer() else -1
        options = [
            f"-DDIFFUSE={self.diffuse}",
            f"-DSPECULAR={self.specular}",
            f"-DEXPONENT={exponent}",
            f"-DSHININESS={float(n)!r}f",
            f"-DTEXTURE={int(texture)}",
            f"-DVIEW={int(per_pixel_view)}",
            f"-DMAP_H={max(map_height, 2)}",
            f"-DKD={material.kd!r}f",
            f"-DKS={material.ks!r}f",
            f"-DSPECULAR_SCALE={material.ks * 2 * np.pi / (n + 1) / material.attenuation_k!r}f",
            f"-DBLOCK={BLOCK}",
            f"-DLANES={self.lanes}",
            "-cl-denorms-are-zero",
            "-cl-mad-enable",
        ]
        self.options = tuple(options)
        self.kernel = cl.Kernel(self.rt.program("relight.cl", self.options), "relight")
        self._map_key: object = None
        self._map_buf = cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY, 16)
        self._capacity = 0
        self._lights_key: object = None
        self.kernel_ms = 0.0
        """The last call's kernel time alone, without packing and transfers."""

    def _light_table(self, lights: LightSet, rotation: np.ndarray) -> np.ndarray:
        m = self.material
        table = np.zeros((max(lights.count, 1), 6), np.float32)
        table[: lights.count, 0:3] = lights.directions @ rotation.T
        table[: lights.count, 3:6] = lights.power_rgb / m.attenuation_k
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
        albedo: np.ndarray | None,
        lights: LightSet,
        rotation: np.ndarray,
        specular_map: SpecularMap | None = None,
    ) -> np.ndarray:
        """Radiance (M, 3) float32 at M pixels from their normals, view vectors and albedo (M, 3).

        ``views`` is read only when :attr:`uses_view` (a specular term with per-pixel view),
        and ``albedo`` only with texture; either may be None otherwise.
        """
        count = len(normals)
        padded = -(-count // self.lanes) * self.lanes
        if padded == 0:
            return np.zeros((0, 3), np.float32)
        inputs = [normals] + ([views] if self.uses_view else []) + ([albedo] if self.texture else [])
        planes = np.zeros((3 * len(inputs), padded), np.float32)
        for i, values in enumerate(inputs):
            planes[3 * i : 3 * i + 3, :count] = values.T
        ctx, q, mf = self.rt.context, self.rt.queue, cl.mem_flags
        if self._capacity < padded:  # the subject's pixel buffers grow, and are kept
            self._capacity = padded + padded // 4
            self._pixels_buf = cl.Buffer(ctx, mf.READ_ONLY, 9 * self._capacity * 4)  # the most planes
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
            rows = specular_map.radiance.shape[0]
            if rows != self.map_height:  # MAP_H is compiled in
                raise ValueError(f"this kernel was built for a {self.map_height}-row map, not {rows}")
            if self._map_key is not specular_map:
                data = np.ascontiguousarray(specular_map.radiance, np.float32)
                self._map_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=data)
                self._map_key = specular_map
        out = np.empty((3, padded), np.float32)
        groups = padded // self.lanes
        event = self.kernel(
            q,
            (-(-groups // self.work_group) * self.work_group,),
            (self.work_group,),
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
        self.kernel_ms = (event.profile.end - event.profile.start) * 1e-6
        return out[:, :count].T
