"""The Python side of ``hull.cl``: the rig's geometry on the device, the views' distance fields
packed into one byte buffer per frame, and the call.

It takes arrays and numbers only; :class:`station.subject.hull.depth.HullDepthStage` computes the
geometry and the fields, and its float64 numpy twin is
:func:`station.subject.hull.depth.hull_depth_reference`. A program is built per (view count,
lanes, output row, near limit) and cached by the runtime; the buffers are kept between frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyopencl as cl

from station.kernels.runtime import Runtime

__all__ = ["PROBE", "HullKernel"]

PROBE = 4e-6
"""Where the kernel tests a ray past the end of a step, as a fraction of its depth (8 µm at 2 m):
about 30 ulp of float32, clear of its rounding of the projection, so the test sees the pixel the
ray enters. A piece of hull thinner than a few of these along a ray may be missed."""
WORK_GROUP = (2, 4)
"""Work-items (tiles of 4 × lanes / 4 pixels) per group, along a row and down: 128 pixels at 16
lanes; (1, 8) to (4, 4) measured the same within noise."""
TILE_WIDTH = 4
"""Pixels across one work-item's tile (hull.cl's 4)."""
GATHER_SLACK = 3
"""Bytes past the fields that the kernel's 4-byte gather may read."""


class HullKernel:
    """The hull's z-depth for one rig: ``hull.cl`` built for its view count, the rig's geometry
    uploaded once, the distance fields each frame."""

    def __init__(
        self,
        rt: Runtime,
        *,
        centre: np.ndarray,
        pixel_to_ray: np.ndarray,
        box_m: tuple[np.ndarray, np.ndarray],
        view_centres: np.ndarray,
        view_rays: np.ndarray,
        size: tuple[int, int],
        near_m: float,
        lanes: int | None = None,
    ) -> None:
        """``centre`` (3,) and ``pixel_to_ray`` (3, 3) give the virtual ray C + t · M (x, y, 1) of
        pixel (x, y), of z-depth t; ``box_m`` the volume's low and high corners; ``view_centres``
        (N, 3) and ``view_rays`` (N, 3, 3) its homogeneous image a_k + t · H_k (x, y, 1) in each
        view; ``size`` the virtual image's (width, height); ``near_m`` how far in front of every
        camera the hull begins."""
        self.rt = rt
        self.views = len(view_centres)
        self.width, self.height = size
        self.lanes = lanes or rt.device.float_lanes
        tile_height = self.lanes // TILE_WIDTH
        self.row = -(-self.width // TILE_WIDTH) * TILE_WIDTH
        rows = -(-self.height // tile_height) * tile_height
        options = (
            f"-DVIEWS={self.views}",
            f"-DLANES={self.lanes}",
            f"-DROW={self.row}",
            f"-DNEAR_M={float(near_m)!r}f",
            f"-DPROBE={PROBE!r}f",
            "-cl-denorms-are-zero",
            "-cl-mad-enable",
        )
        self.kernel = cl.Kernel(rt.program("hull.cl", options, prelude=("lanes.cl",)), "hull_depth")
        per_view = np.concatenate([view_centres, view_rays.reshape(-1, 9)], axis=1)
        geometry = np.concatenate([centre, pixel_to_ray.ravel(), *box_m, per_view.ravel()]).astype(np.float32)
        mf = cl.mem_flags
        self._geometry = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=geometry)
        self._windows = cl.Buffer(rt.context, mf.READ_ONLY, 6 * 4 * self.views)
        self._depth = np.empty((rows, self.row), np.float32)
        self._depth_buf = cl.Buffer(rt.context, mf.WRITE_ONLY, self._depth.nbytes)
        self._fields_buf: cl.Buffer | None = None
        self._capacity = 0
        groups = (self.row // TILE_WIDTH, rows // tile_height)
        self.global_size = tuple(-(-n // g) * g for n, g in zip(groups, WORK_GROUP, strict=True))
        self.kernel_ms = 0.0
        """The last call's kernel time alone, without the uploads and the download."""

    def __call__(self, fields: Sequence[np.ndarray], origins: Sequence[tuple[int, int]]) -> np.ndarray:
        """z-depth (H, W) float32, NaN where none, from each view's distance field: a uint8
        (h, w) crop of the view's image whose top-left pixel is ``origins[k]`` = (x, y), holding
        every silhouette pixel (0) and, elsewhere, the chessboard distance in pixels to the
        nearest one (saturated at 255)."""
        windows = np.empty((self.views, 6), np.int32)
        start = 0
        for k, (field, (x, y)) in enumerate(zip(fields, origins, strict=True)):
            rows, row = field.shape
            windows[k] = (x, x + row - 1, y, y + rows - 1, row, start - y * row - x)
            start += field.size
        packed = np.concatenate([*(field.ravel() for field in fields), np.zeros(GATHER_SLACK, np.uint8)])
        q = self.rt.queue
        if self._fields_buf is None or self._capacity < packed.nbytes:
            self._capacity = packed.nbytes + packed.nbytes // 4
            self._fields_buf = cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY, self._capacity)
        cl.enqueue_copy(q, self._fields_buf, packed)
        cl.enqueue_copy(q, self._windows, windows)
        event = self.kernel(
            q,
            self.global_size,
            WORK_GROUP,
            self._geometry,
            self._windows,
            self._fields_buf,
            np.int32(self.width),
            np.int32(self.height),
            self._depth_buf,
        )
        cl.enqueue_copy(q, self._depth, self._depth_buf)
        q.finish()
        self.kernel_ms = (event.profile.end - event.profile.start) * 1e-6
        return self._depth[: self.height, : self.width].copy()
