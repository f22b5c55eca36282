"""The Python side of ``merge.cl``: buffers, build options and the call.

Its float64 numpy twin is :func:`station.hdr.merge.merge_reference`. A program is
built per (code type, frame count, code count, saturation code, deghosting) and cached by
the runtime; buffers are kept between calls of the same shape. The reference frame's order
and the deghosting thresholds are arguments, so a sliding window whose newest frame changes
exposure from bracket to bracket needs no rebuild.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyopencl as cl

from station.core.errors import StationError
from station.kernels.runtime import Runtime

__all__ = ["MergeKernel"]

WORK_GROUP = 128
TABLE_ENTRIES = 5
"""Per code and channel: w·L, w, w²σ², L, σ²."""
BOUNDS = 12
"""Per frame: saturated bound, dark bound and their variances, each RGB."""


class MergeKernel:
    """Table-lookup HDR merge for one code depth and saturation code, deghosting or not."""

    def __init__(self, rt: Runtime, bit_depth: int, saturation_code: int, *, deghost: bool = False) -> None:
        self.rt = rt
        self.bit_depth = bit_depth
        self.saturation_code = saturation_code
        self.deghost = deghost
        self.code_dtype = np.uint8 if bit_depth <= 8 else np.uint16
        self._shape: tuple[int, ...] | None = None
        self._tables_key: object = None
        self._order: tuple[int, ...] | None = None

    def _allocate(self, frames: int, shape: tuple[int, ...]) -> None:
        code_t = "uchar" if self.bit_depth <= 8 else "ushort"
        options = (
            f"-DCODE_T={code_t}",
            f"-DFRAMES={frames}",
            f"-DNCODES={1 << self.bit_depth}",
            f"-DSATURATION_CODE={self.saturation_code}",
            f"-DDEGHOST={int(self.deghost)}",
        )
        self.kernel = cl.Kernel(self.rt.program("merge.cl", options), "merge")
        mf, ctx = cl.mem_flags, self.rt.context
        count = int(np.prod(shape))
        self.codes = np.empty((frames, count), self.code_dtype)
        self.codes_buf = cl.Buffer(ctx, mf.READ_ONLY, self.codes.nbytes)
        self.table_buf = cl.Buffer(ctx, mf.READ_ONLY, frames * (1 << self.bit_depth) * 3 * TABLE_ENTRIES * 4)
        self.bounds_buf = cl.Buffer(ctx, mf.READ_ONLY, frames * BOUNDS * 4)
        self.rank_buf = cl.Buffer(ctx, mf.READ_ONLY, frames * 4)
        self.outputs: tuple[np.ndarray, np.ndarray, np.ndarray] = (
            np.empty(shape, np.float32),
            np.empty(shape, np.float32),
            np.empty(shape, np.uint8),
        )
        self.out_bufs = [cl.Buffer(ctx, mf.WRITE_ONLY, host.nbytes) for host in self.outputs]
        self._shape = (frames, *shape)
        self._tables_key = None
        self._order = None

    def __call__(
        self,
        pixels: Sequence[np.ndarray],
        table: np.ndarray,
        bounds: np.ndarray,
        tables_key: object,
        order: Sequence[int] | None = None,
        ghost: tuple[float, float] = (4.0, 0.0),
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Radiance, variance and flags, each shaped like one frame: flags & 3 is 0 measured,
        1 saturated, 2 dark; the value 4 (bit 2) marks a pixel where deghosting left out a usable frame.

        ``table`` is (frames, codes, 3, 5) float32: (w·L, w, w²σ², L, σ²) per code and channel;
        ``bounds`` (frames, 4, 3) float32 (:func:`~station.hdr.merge.frame_bounds`); both are
        uploaded only when ``tables_key`` changes. ``order``: the frames, reference first
        (:func:`~station.hdr.deghost.reference_order`; None: the longest exposure's first, then
        the others, longest first); ``ghost``: (k, ρ). Both matter only to a deghosting kernel.
        """
        shape = pixels[0].shape
        frames = len(pixels)
        if self._shape != (frames, *shape):
            self._allocate(frames, shape)
        q = self.rt.queue
        if self._tables_key != tables_key:
            cl.enqueue_copy(q, self.table_buf, np.ascontiguousarray(table, np.float32))
            cl.enqueue_copy(q, self.bounds_buf, np.ascontiguousarray(bounds, np.float32))
            self._tables_key = tables_key
        wanted = tuple(range(frames - 1, -1, -1)) if order is None else tuple(int(i) for i in order)
        if sorted(wanted) != list(range(frames)):
            raise StationError(f"the reference order {wanted} is not a permutation of {frames} frames")
        if self._order != wanted:
            rank = np.empty(frames, np.int32)
            rank[list(wanted)] = np.arange(frames, dtype=np.int32)
            cl.enqueue_copy(q, self.rank_buf, rank)
            self._order = wanted
        for k, frame in enumerate(pixels):
            self.codes[k] = frame.reshape(-1)
        cl.enqueue_copy(q, self.codes_buf, self.codes)
        count = int(np.prod(shape)) // 3
        sigmas, relative = ghost
        self.kernel(
            q,
            ((count + WORK_GROUP - 1) // WORK_GROUP * WORK_GROUP,),
            (WORK_GROUP,),
            self.codes_buf,
            self.table_buf,
            self.bounds_buf,
            self.rank_buf,
            np.int32(wanted[0]),
            np.float32(sigmas * sigmas),
            np.float32(relative * relative),
            *self.out_bufs,
            np.int32(count),
        )
        for host, buf in zip(self.outputs, self.out_bufs, strict=True):
            cl.enqueue_copy(q, host, buf)
        q.finish()
        radiance, variance, flags = self.outputs
        return radiance.copy(), variance.copy(), flags.copy()
