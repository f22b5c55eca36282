"""The Python side of ``merge.cl``: buffers, build options and the call.

Its float64 numpy twin is :func:`station.hdr.merge.merge_reference`. A program is
built per (code type, frame count, code count, saturation code) and cached by the
runtime; buffers are kept between calls of the same shape.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyopencl as cl

from station.kernels.runtime import Runtime

__all__ = ["MergeKernel"]

WORK_GROUP = 128


class MergeKernel:
    """Table-lookup HDR merge for one code depth and saturation code."""

    def __init__(self, rt: Runtime, bit_depth: int, saturation_code: int) -> None:
        self.rt = rt
        self.bit_depth = bit_depth
        self.saturation_code = saturation_code
        self.code_dtype = np.uint8 if bit_depth <= 8 else np.uint16
        self._shape: tuple[int, ...] | None = None
        self._tables_key: object = None

    def _allocate(self, frames: int, shape: tuple[int, ...]) -> None:
        code_t = "uchar" if self.bit_depth <= 8 else "ushort"
        options = (
            f"-DCODE_T={code_t}",
            f"-DFRAMES={frames}",
            f"-DNCODES={1 << self.bit_depth}",
            f"-DSATURATION_CODE={self.saturation_code}",
        )
        self.kernel = cl.Kernel(self.rt.program("merge.cl", options), "merge")
        mf, ctx = cl.mem_flags, self.rt.context
        count = int(np.prod(shape))
        self.codes = np.empty((frames, count), self.code_dtype)
        self.codes_buf = cl.Buffer(ctx, mf.READ_ONLY, self.codes.nbytes)
        self.table_buf = cl.Buffer(ctx, mf.READ_ONLY, frames * (1 << self.bit_depth) * 12 * 4)
        self.bounds_buf = cl.Buffer(ctx, mf.READ_ONLY, 6 * 4)
        self.outputs: tuple[np.ndarray, np.ndarray, np.ndarray] = (
            np.empty(shape, np.float32),
            np.empty(shape, np.float32),
            np.empty(shape, np.uint8),
        )
        self.out_bufs = [cl.Buffer(ctx, mf.WRITE_ONLY, host.nbytes) for host in self.outputs]
        self._shape = (frames, *shape)
        self._tables_key = None

    def __call__(
        self, pixels: Sequence[np.ndarray], table: np.ndarray, bounds: np.ndarray, tables_key: object
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Radiance, variance and flags (0 measured, 1 saturated, 2 dark), each shaped like one frame.

        ``table`` is (frames, codes, 3, 4) float32: (w·L, w, w²σ², L) per code and channel; it is
        uploaded only when ``tables_key`` changes.
        """
        shape = pixels[0].shape
        if self._shape != (len(pixels), *shape):
            self._allocate(len(pixels), shape)
        q = self.rt.queue
        if self._tables_key != tables_key:
            cl.enqueue_copy(q, self.table_buf, np.ascontiguousarray(table, np.float32))
            self._tables_key = tables_key
        cl.enqueue_copy(q, self.bounds_buf, np.ascontiguousarray(bounds, np.float32))
        for k, frame in enumerate(pixels):
            self.codes[k] = frame.reshape(-1)
        cl.enqueue_copy(q, self.codes_buf, self.codes)
        count = int(np.prod(shape)) // 3
        self.kernel(
            q,
            ((count + WORK_GROUP - 1) // WORK_GROUP * WORK_GROUP,),
            (WORK_GROUP,),
            self.codes_buf,
            self.table_buf,
            self.bounds_buf,
            *self.out_bufs,
            np.int32(count),
        )
        for host, buf in zip(self.outputs, self.out_bufs, strict=True):
            cl.enqueue_copy(q, host, buf)
        q.finish()
        radiance, variance, flags = self.outputs
        return radiance.copy(), variance.copy(), flags.copy()
