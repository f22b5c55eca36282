"""The Python side of ``normals.cl``: padded depth, planes out, build options and the call.

Its float64 numpy twins are the stencils of :mod:`station.subject.normals`. A program is
built per (method, edge threshold, curvature, image width) and cached by the runtime;
buffers are kept between calls of the same size.
"""

from __future__ import annotations

import cv2
import numpy as np
import pyopencl as cl

from station.kernels.runtime import Runtime

__all__ = ["KERNEL_METHODS", "NormalsKernel", "padded_layout", "stencil_options"]

KERNEL_METHODS = {"four": 0, "eight": 1, "adaptive": 2}
LANES = 8
ROWS_PER_GROUP = 4


def padded_layout(width: int) -> tuple[int, int]:
    """(ROW, PITCH) of normals.cl's padded depth for an image ``width`` wide: ROW floats per
    row of output groups, and PITCH per padded row (a NaN border, and room for the last
    group's right neighbours)."""
    row = -(-width // LANES) * LANES
    return row, row + LANES


def stencil_options(method: str, edge_threshold: float, curvature: float, width: int) -> tuple[str, ...]:
    """normals.cl's build options for one stencil and image width."""
    row, pitch = padded_layout(width)
    return (
        f"-DMETHOD={KERNEL_METHODS[method]}",
        f"-DEDGE={edge_threshold!r}f",
        f"-DCURVATURE={curvature!r}f",
        f"-DPITCH={pitch}",
        f"-DROW={row}",
        "-cl-denorms-are-zero",
    )


class NormalsKernel:
    """Normals of depth (metres, NaN = none) by one stencil, on the selected OpenCL device."""

    def __init__(self, rt: Runtime, method: str, edge_threshold: float, curvature: float) -> None:
        self.rt = rt
        self.method, self.edge_threshold, self.curvature = method, edge_threshold, curvature
        self._shape: tuple[int, int] | None = None

    def _allocate(self, shape: tuple[int, int]) -> None:
        height, width = shape
        row, self.pitch = padded_layout(width)
        options = stencil_options(self.method, self.edge_threshold, self.curvature, width)
        self.kernel = cl.Kernel(self.rt.program("normals.cl", options), "normals")
        mf, ctx = cl.mem_flags, self.rt.context
        self.padded = np.full((height + 2) * self.pitch + LANES, np.nan, np.float32)
        self.interior = self.padded[: (height + 2) * self.pitch].reshape(height + 2, self.pitch)[
            1 : height + 1, 1 : width + 1
        ]
        self.planes = np.empty((3, height, row), np.float32)
        self.valid = np.empty((height, row), np.uint8)
        self.depth_buf = cl.Buffer(ctx, mf.READ_ONLY, self.padded.nbytes)
        self.planes_buf = cl.Buffer(ctx, mf.WRITE_ONLY, self.planes.nbytes)
        self.valid_buf = cl.Buffer(ctx, mf.WRITE_ONLY, self.valid.nbytes)
        self.global_size = (row // LANES, -(-height // ROWS_PER_GROUP) * ROWS_PER_GROUP)
        self._shape = shape

    def __call__(
        self, depth_m: np.ndarray, lens: tuple[float, float, float, float]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Unit normals (H, W, 3) float32, NaN where none, and the validity mask, for z-depth seen
        through a pinhole ``lens`` (fx, fy, cx, cy in pixels, OpenCV's convention: pixel (i, j) at (i, j))."""
        if self._shape != depth_m.shape:
            self._allocate(depth_m.shape)
        height, width = depth_m.shape
        self.interior[...] = depth_m
        q = self.rt.queue
        cl.enqueue_copy(q, self.depth_buf, self.padded)
        fx, fy, cx, cy = lens
        self.kernel(
            q,
            self.global_size,
            None,
            self.depth_buf,
            np.float32(fx),
            np.float32(fy),
            np.float32(cx),
            np.float32(cy),
            np.int32(width),
            np.int32(height),
            self.planes_buf,
            self.valid_buf,
        )
        cl.enqueue_copy(q, self.planes, self.planes_buf)
        cl.enqueue_copy(q, self.valid, self.valid_buf)
        q.finish()
        normals = cv2.merge([plane[:, :width] for plane in self.planes])
        return normals, self.valid[:, :width].astype(bool)
