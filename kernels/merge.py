"""The Python side of ``merge.cl``: buffers, build options and the call.

Its float64 numpy twin is :func:`station.stages.merge.merge_reference`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyopencl as cl

from kernels.runtime import runtime

__all__ = ["MergeKernel"]

WORK_GROUP = 256


class MergeKernel:
    """Table-lookup HDR merge for one code depth; buffers are kept between calls of the same size."""

    def __init__(self, bit_depth: int) -> None:
        self.rt = runtime()
        self.code_dtype = np.uint8 if bit_depth <= 8 else np.uint16
        code_t = "uchar" if bit_depth <= 8 else "ushort"
        self.kernel = cl.Kernel(self.rt.program("merge.cl", (f"-DCODE_T={code_t}",)), "merge")
        self._shape: tuple[int, ...] | None = None
        self._tables_key: object = None

    def _allocate(self, frames: int, shape: tuple[int, ...], ncodes: int) -> None:
        mf, ctx = cl.mem_flags, self.rt.context
        count = int(np.prod(shape))
        self.codes = np.empty((frames, count), self.code_dtype)
        self.codes_buf = cl.Buffer(ctx, mf.READ_ONLY, self.codes.nbytes)
        self.table_bufs = [cl.Buffer(ctx, mf.READ_ONLY, frames * ncodes * 3 * 4) for _ in range(3)]
        self.sat_buf = cl.Buffer(ctx, mf.READ_ONLY, 3 * 4)
        self.bounds_buf = cl.Buffer(ctx, mf.READ_ONLY, 6 * 4)
        self.radiance = np.empty(shape, np.float32)
        self.variance = np.empty(shape, np.float32)
        self.flags = np.empty(shape, np.uint8)
        self.out_bufs = [
            cl.Buffer(ctx, mf.WRITE_ONLY, self.radiance.nbytes),
            cl.Buffer(ctx, mf.WRITE_ONLY, self.variance.nbytes),
            cl.Buffer(ctx, mf.WRITE_ONLY, self.flags.nbytes),
        ]
        self._shape = (frames, *shape)
        self._tables_key = None

    def __call__(
        self,
        pixels: Sequence[np.ndarray],
        value: np.ndarray,
        weight: np.ndarray,
        spread: np.ndarray,
        saturation_code: int,
        bounds: np.ndarray,
        tables_key: object,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Radiance, variance and flags (0 measured, 1 saturated, 2 dark), each shaped like one frame.

        The tables are uploaded only when ``tables_key`` changes.
        """
        shape = pixels[0].shape
        frames, ncodes = value.shape[0], value.shape[1]
        if self._shape != (frames, *shape):
            self._allocate(frames, shape, ncodes)
        q = self.rt.queue
        if self._tables_key != tables_key:
            for buf, table in zip(self.table_bufs, (value, weight, spread), strict=True):
                cl.enqueue_copy(q, buf, table)
            cl.enqueue_copy(q, self.sat_buf, np.full(3, saturation_code, np.int32))
            self._tables_key = tables_key
        cl.enqueue_copy(q, self.bounds_buf, np.ascontiguousarray(bounds, np.float32))
        for k, frame in enumerate(pixels):
            self.codes[k] = frame.reshape(-1)
        cl.enqueue_copy(q, self.codes_buf, self.codes)
        count = self.codes.shape[1]
        self.kernel(
            q,
            ((count + WORK_GROUP - 1) // WORK_GROUP * WORK_GROUP,),
            (WORK_GROUP,),
            self.codes_buf,
            *self.table_bufs,
            self.sat_buf,
            self.bounds_buf,
            *self.out_bufs,
            np.int32(count),
            np.int32(frames),
            np.int32(ncodes),
        )
        for host, buf in zip((self.radiance, self.variance, self.flags), self.out_bufs, strict=True):
            cl.enqueue_copy(q, host, buf)
        q.finish()
        return self.radiance.copy(), self.variance.copy(), self.flags.copy()
