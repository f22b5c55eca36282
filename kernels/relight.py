"""The Python side of ``relight.cl``: build options, device buffers and the call.

It takes arrays and numbers only; :class:`station.subject.phong_opencl.OpenClPhong` packs a
scene's lights and material into them, and its float64 numpy twin is
:func:`station.subject.phong.phong`. A program is
built per scene (:class:`RelightBuild`) and cached by the runtime, so what a scene does
not use is compiled out; the build time is in the runtime's ``build_ms``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from station.kernels.runtime import Runtime

__all__ = [
    "CONSTANTS",
    "DIFFUSE_TERMS",
    "LIGHT_FIELDS",
    "SPECULAR_TERMS",
    "RelightBuild",
    "RelightKernel",
    "power_chain",
]

DIFFUSE_TERMS = {"none": 0, "lights": 1, "sh9": 2, "irradiance": 3}
"""The diffuse term by name, as relight.cl's ``DIFFUSE`` build option."""
SPECULAR_TERMS = {"none": 0, "lights": 1, "prefiltered": 2}
"""The specular term by name, as relight.cl's ``SPECULAR`` build option."""
LIGHT_FIELDS = 6
"""Floats per light: direction x y z in the subject camera's frame, power r g b / k."""
CONSTANTS = 3 + 27 + 9
"""The scene's constants: ambient rgb, SH9 (9 × 3, × the cosine lobe × k_d / k), rotation (3 × 3)."""
WORK_GROUP = 16
"""Work-items per group (8 to 32 measured the same here, within noise)."""
BLOCK = 256
"""Lights per partial sum in the kernel's light loop."""


def power_chain(exponent: int) -> str:
    """OpenCL source of ``vf lobe_power(vf x)`` = x^exponent as straight-line code: the
    binary method's squarings and multiplies (x^20: x², x⁴, x⁵, x¹⁰, x²⁰), 2·log₂ n at most.

    relight.cl's loop over the exponent's bits was left rolled by PoCL's compiler although its
    bound is a build constant; written out it gave the same output 1.5× faster at n = 20.
    """
    if exponent < 0:
        raise ValueError(f"the power chain needs an exponent >= 0, not {exponent}")
    lines: list[str] = []

    def power(n: int) -> str:
        """The name of x^n, its line appended after those it uses (each n is reached once)."""
        if n <= 1:
            return "x" if n == 1 else "(vf)(1.0f)"
        if n % 2:
            product = f"{power(n - 1)} * x"
        else:
            half = power(n // 2)
            product = f"{half} * {half}"
        lines.append(f"    const vf x{n} = {product};")
        return f"x{n}"

    result = power(exponent)
    return "\n".join(["inline vf lobe_power(const vf x)", "{", *lines, f"    return {result};", "}", ""])


@dataclass(frozen=True)
class RelightBuild:
    """What relight.cl compiles in for one scene (see the build options in relight.cl)."""

    diffuse: str
    specular: str
    shininess: float
    kd: float
    ks: float
    specular_scale: float
    """k_s · 2π/(n + 1) / k: the prefiltered map's value to radiance."""
    texture: bool
    per_pixel_view: bool
    map_height: int
    irradiance_height: int = 0
    """Rows of the irradiance map (the ``irradiance`` diffuse term; 0 without it)."""
    irradiance_scale: float = 0.0
    """k_d / k: the irradiance map's value to radiance."""

    def options(self, lanes: int) -> tuple[str, ...]:
        n = self.shininess
        exponent = int(n) if float(n).is_integer() else -1
        return (
            f"-DDIFFUSE={DIFFUSE_TERMS[self.diffuse]}",
            f"-DSPECULAR={SPECULAR_TERMS[self.specular]}",
            f"-DEXPONENT={exponent}",
            f"-DSHININESS={float(n)!r}f",
            f"-DTEXTURE={int(self.texture)}",
            f"-DVIEW={int(self.per_pixel_view)}",
            f"-DMAP_H={max(self.map_height, 2)}",
            f"-DIRR_H={max(self.irradiance_height, 2)}",
            f"-DIRRADIANCE_SCALE={self.irradiance_scale!r}f",
            f"-DKD={self.kd!r}f",
            f"-DKS={self.ks!r}f",
            f"-DSPECULAR_SCALE={self.specular_scale!r}f",
            f"-DBLOCK={BLOCK}",
            f"-DLANES={lanes}",
            "-cl-denorms-are-zero",
            "-cl-mad-enable",
        )

    @property
    def generated(self) -> str:
        """Source written for this build: the unrolled power of an integer Phong exponent."""
        n = self.shininess
        if self.specular != "lights" or not float(n).is_integer() or n < 0:
            return ""
        return power_chain(int(n))


class RelightKernel:
    """Eq. 4 at compacted pixels for one :class:`RelightBuild`; lights and the specular and
    irradiance maps stay on the device until :meth:`set_lights`, :meth:`set_map` or
    :meth:`set_irradiance` replaces them."""

    def __init__(self, rt: Runtime, build: RelightBuild, *, lanes: int | None = None) -> None:
        self.rt = rt
        self.build = build
        self.lanes = lanes or rt.device.float_lanes
        self.uses_view = build.specular != "none" and build.per_pixel_view
        self.options = build.options(self.lanes)
        self.generated = build.generated
        program = rt.program("relight.cl", self.options, prelude=("lanes.cl",), generated=self.generated)
        self.kernel = cl.Kernel(program, "relight")
        self._map_buf = cl.Buffer(rt.context, cl.mem_flags.READ_ONLY, 16)
        self._map_set = False
        self._irr_buf = cl.Buffer(rt.context, cl.mem_flags.READ_ONLY, 16)
        self._irr_set = False
        self._lights_buf: cl.Buffer | None = None
        self._constants_buf: cl.Buffer | None = None
        self._light_count = 0
        self._capacity = 0
        self._pixels_buf: cl.Buffer | None = None
        self._out_buf: cl.Buffer | None = None
        self._count = np.zeros(1, np.int32)
        self._count_buf = cl.Buffer(rt.context, cl.mem_flags.READ_ONLY, 4)
        self.kernel_ms = 0.0
        """The last call's kernel time alone, without packing and transfers."""

    def set_lights(self, table: np.ndarray, count: int, constants: np.ndarray) -> None:
        """Upload the lights, (≥ 1, LIGHT_FIELDS) float32 of which the first ``count`` are used,
        and the scene's (CONSTANTS,) float32 constants."""
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        self._lights_buf = cl.Buffer(self.rt.context, flags, hostbuf=np.ascontiguousarray(table, np.float32))
        self._constants_buf = cl.Buffer(
            self.rt.context, flags, hostbuf=np.ascontiguousarray(constants, np.float32)
        )
        self._light_count = count

    def set_map(self, radiance: np.ndarray) -> None:
        """Upload the prefiltered specular map (MAP_H, 2·MAP_H, 3); its height is compiled in."""
        self._map_buf = self._upload_map(radiance, self.build.map_height)
        self._map_set = True

    def set_irradiance(self, irradiance: np.ndarray) -> None:
        """Upload the irradiance map (IRR_H, 2·IRR_H, 3); its height is compiled in."""
        self._irr_buf = self._upload_map(irradiance, self.build.irradiance_height)
        self._irr_set = True

    def _upload_map(self, image: np.ndarray, rows: int) -> cl.Buffer:
        if image.shape[0] != rows:
            raise ValueError(f"this kernel was built for a {rows}-row map, not {image.shape[0]}")
        data = np.ascontiguousarray(image, np.float32)
        return cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=data)

    def __call__(
        self, normals: np.ndarray, views: np.ndarray | None, albedo: np.ndarray | None
    ) -> np.ndarray:
        """Radiance (M, 3) float32 at M pixels from their unit normals, view vectors and albedo (M, 3).

        ``views`` is read only when :attr:`uses_view` (a specular term with per-pixel view),
        and ``albedo`` only with texture; either may be None otherwise.
        """
        self.check_ready()
        count = len(normals)
        padded = -(-count // self.lanes) * self.lanes
        if padded == 0:
            return np.zeros((0, 3), np.float32)
        pixels_buf, out_buf = self._upload(self._planes(normals, views, albedo, count, padded), padded)
        q = self.rt.queue
        self._count[0] = padded
        cl.enqueue_copy(q, self._count_buf, self._count)
        event = self.enqueue(q, padded, self._count_buf, pixels_buf, out_buf)
        out = np.empty((3, padded), np.float32)
        cl.enqueue_copy(q, out, out_buf)
        q.finish()
        self.kernel_ms = (event.profile.end - event.profile.start) * 1e-6
        return out[:, :count].T

    def enqueue(
        self,
        queue: cl.CommandQueue,
        stride: int,
        count: cl.Buffer,
        pixels: cl.Buffer,
        out: cl.Buffer,
    ) -> cl.Event:
        """Shade the first ``count`` (an int on the device) of pixel planes already on the device,
        ``stride`` floats each (a multiple of LANES), into ``out``'s planes r g b; not waited for."""
        self.check_ready()
        groups = stride // self.lanes
        return self.kernel(
            queue,
            (-(-groups // WORK_GROUP) * WORK_GROUP,),
            (WORK_GROUP,),
            np.int32(stride),
            count,
            pixels,
            self._lights_buf,
            np.int32(self._light_count),
            self._constants_buf,
            self._map_buf,
            self._irr_buf,
            out,
        )

    def check_ready(self) -> None:
        """Refuse a call before the lights and the maps this build reads are on the device."""
        if self._lights_buf is None or self._constants_buf is None:
            raise ValueError("set_lights comes before the first call")
        if self.build.specular == "prefiltered" and not self._map_set:
            raise ValueError("the prefiltered specular path needs a specular map")
        if self.build.diffuse == "irradiance" and not self._irr_set:
            raise ValueError("the irradiance diffuse path needs an irradiance map")

    def _planes(
        self,
        normals: np.ndarray,
        views: np.ndarray | None,
        albedo: np.ndarray | None,
        count: int,
        padded: int,
    ) -> np.ndarray:
        """The pixels as planes of ``padded`` floats: n, then v and the albedo where the build reads them."""
        inputs = [normals]
        if self.uses_view:
            if views is None:
                raise ValueError("this build reads a view vector per pixel")
            inputs.append(views)
        if self.build.texture:
            if albedo is None:
                raise ValueError("this build reads an albedo per pixel")
            inputs.append(albedo)
        planes = np.zeros((3 * len(inputs), padded), np.float32)
        for i, values in enumerate(inputs):
            planes[3 * i : 3 * i + 3, :count] = values.T
        return planes

    def _upload(self, planes: np.ndarray, padded: int) -> tuple[cl.Buffer, cl.Buffer]:
        """The pixel and output buffers, grown (and kept) for the subject's pixel count."""
        if self._capacity < padded or self._pixels_buf is None or self._out_buf is None:
            self._capacity = padded + padded // 4
            mf = cl.mem_flags
            self._pixels_buf = cl.Buffer(
                self.rt.context, mf.READ_ONLY, 9 * self._capacity * 4
            )  # the most planes
            self._out_buf = cl.Buffer(self.rt.context, mf.WRITE_ONLY, 3 * self._capacity * 4)
        cl.enqueue_copy(self.rt.queue, self._pixels_buf, planes)
        return self._pixels_buf, self._out_buf
