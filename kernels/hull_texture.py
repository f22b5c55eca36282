"""The Python side of ``hull_texture.cl``: the rig's geometry on the device, the frame's points,
silhouettes and colours, and the calls.

It takes arrays and numbers only; :class:`station.subject.hull.texture.HullTextureStage` computes
the geometry and compacts the points, and its numpy stage (the same z-buffer visibility, float32,
:mod:`station.subject.hull.visibility`) and float64 reference are in
:mod:`station.subject.hull.texture`. A program is built per
:class:`TextureBuild` and cached by the runtime; the buffers are kept between frames, and each
view's colours are read where they lie (``USE_HOST_PTR``, no copy on a CPU device).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from station.kernels.runtime import Runtime

__all__ = ["MAX_VIEWS", "TextureBuild", "TextureKernel"]

MAX_VIEWS = 16
"""The most views the kernel takes (hull_texture.cl's MAX_VIEWS: one colour argument each)."""
WORK_GROUP = 8
"""Work-items (of LANES points each) per group."""
INFINITE_BITS = np.array([np.inf], np.float32).view(np.int32)
"""An empty z-buffer cell: +inf's bits, above every positive float's."""


@dataclass(frozen=True)
class TextureBuild:
    """What hull_texture.cl is built for: its build options, and the slope's reach that the
    geometry carries (the texture module names each)."""

    views: int
    """Cameras of the rig."""
    blend: int
    """Views blended per point."""
    size: tuple[int, int]
    """The virtual image's (width, height)."""
    cell_px: int
    near_m: float
    footprint: float
    surface_offset_m: float
    slope_reach_cells: float
    max_slope: float
    min_penalty_rad: float
    normal_edge: float

    def options(self, lanes: int) -> tuple[str, ...]:
        width, height = self.size
        return (
            f"-DVIEWS={self.views}",
            f"-DLANES={lanes}",
            f"-DBLEND={self.blend}",
            f"-DWIDTH={width}",
            f"-DHEIGHT={height}",
            f"-DCELL={self.cell_px}",
            f"-DNEAR_M={float(self.near_m)!r}f",
            f"-DFOOTPRINT={float(self.footprint)!r}f",
            f"-DOFFSET_M={float(self.surface_offset_m)!r}f",
            f"-DMAX_SLOPE={float(self.max_slope)!r}f",
            f"-DMIN_PENALTY={float(self.min_penalty_rad)!r}f",
            f"-DNORMAL_EDGE={float(self.normal_edge)!r}f",
            "-cl-denorms-are-zero",
            "-cl-mad-enable",
        )


class TextureKernel:
    """The blended colours of a frame's hull points for one rig: hull_texture.cl built for it,
    the geometry uploaded once, the points, silhouettes and colours each frame."""

    def __init__(
        self,
        rt: Runtime,
        build: TextureBuild,
        *,
        pixel_to_offset: np.ndarray,
        view_homographies: np.ndarray,
        view_offsets: np.ndarray,
        view_centres: np.ndarray,
        focals_px: np.ndarray,
        sizes: np.ndarray,
        lanes: int | None = None,
    ) -> None:
        """``pixel_to_offset`` (3, 3) M gives X − C = z · M (column, row, 1) for a virtual pixel
        of z-depth z, C the virtual centre; per view, ``view_homographies`` (N, 3, 3) K R M and
        ``view_offsets`` (N, 3) K (R C + t), so that K (R X + t) = z · K R M (column, row, 1) +
        K (R C + t); ``view_centres`` (N, 3) the camera's centre less C; ``focals_px`` (N,) its
        shorter focal length; ``sizes`` (N, 2) its (width, height)."""
        if build.views > MAX_VIEWS:
            raise ValueError(f"the texture kernel takes at most {MAX_VIEWS} views, not {build.views}")
        self.rt, self.build = rt, build
        self.lanes = lanes or rt.device.float_lanes
        program = rt.program("hull_texture.cl", build.options(self.lanes), prelude=("lanes.cl",))
        reach_px = build.slope_reach_cells * build.cell_px
        self._splat, self._erode, self._texture = (
            cl.Kernel(program, name) for name in ("splat", "erode", "texture")
        )
        per_view = np.concatenate(
            [
                view_homographies.reshape(-1, 9),
                view_offsets,
                view_centres,
                reach_px / np.reshape(focals_px, (-1, 1)),
            ],
            axis=1,
        )
        geometry = np.concatenate([pixel_to_offset.ravel(), per_view.ravel()]).astype(np.float32)
        sizes = np.asarray(sizes, np.int64).reshape(-1, 2)
        cells = -(-sizes // build.cell_px)  # (columns, rows) of each z-buffer
        cells[:, 0] = -(-cells[:, 0] // self.lanes) * self.lanes  # a row of whole vectors
        self._mask_offsets = np.concatenate([[0], np.cumsum(sizes[:, 0] * sizes[:, 1])])
        cell_offsets = np.concatenate([[0], np.cumsum(cells[:, 0] * cells[:, 1])])
        table = np.column_stack([sizes, self._mask_offsets[:-1], cell_offsets[:-1], cells]).astype(np.int32)
        self._erode_size = (int(cells[:, 0].max()) // self.lanes, int(cells[:, 1].max()), build.views)
        mf, ctx = cl.mem_flags, rt.context
        self._geometry = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=geometry)
        self._table = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=table)
        width, height = build.size
        self._depth = cl.Buffer(ctx, mf.READ_ONLY, 4 * width * height)
        self._masks = cl.Buffer(ctx, mf.READ_ONLY, int(self._mask_offsets[-1]) + 3)  # gathers read words
        self._zbuffer_bytes = 4 * int(cell_offsets[-1])
        self._zbuffer = cl.Buffer(ctx, mf.READ_WRITE, self._zbuffer_bytes)
        self._front = cl.Buffer(ctx, mf.READ_WRITE, self._zbuffer_bytes)
        self._unseen = cl.Buffer(ctx, mf.READ_WRITE, 4)
        self._unused = cl.Buffer(ctx, mf.READ_ONLY, 16)  # the colour arguments past the views
        self._capacity = 0
        self._pixels: cl.Buffer | None = None
        self._colours: cl.Buffer | None = None
        self.kernel_ms = 0.0
        """The last call's kernel time, splat to texture, without the transfers."""

    def __call__(
        self,
        pixels: np.ndarray,
        depth_m: np.ndarray,
        silhouettes: Sequence[np.ndarray],
        colours: Sequence[np.ndarray],
    ) -> tuple[np.ndarray, int]:
        """The colours (3, n) float32, a plane per channel, of the hull points at the flat
        virtual ``pixels`` (n,) of ``depth_m`` (virtual (H, W) z-depth, NaN where none), from the
        views' bool silhouettes and float32 linear RGB colours, and how many of the points no
        view sees."""
        count = len(pixels)
        if count == 0:
            return np.zeros((3, 0), np.float32), 0
        block = self.lanes * WORK_GROUP
        points = np.empty(-(-count // block) * block, np.int32)
        points[:count] = pixels
        points[count:] = pixels[-1]  # the padding repeats a point: its splat changes nothing
        pixels_buf, colours_buf = self._buffers(len(points))
        # The host arrays, held until the queue finishes: the copies and the kernels read them.
        depth = np.ascontiguousarray(depth_m, np.float32)
        masks = [np.ascontiguousarray(mask).view(np.uint8) for mask in silhouettes]
        images = [np.ascontiguousarray(image, np.float32) for image in colours]
        self._upload(points, pixels_buf, depth, masks)
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.USE_HOST_PTR
        views = [cl.Buffer(self.rt.context, flags, hostbuf=image) for image in images]
        first, last = self._run(count, len(points), pixels_buf, colours_buf, views)
        planes = np.empty((3, len(points)), np.float32)
        unseen = np.empty(1, np.int32)
        q = self.rt.queue
        cl.enqueue_copy(q, planes, colours_buf, is_blocking=False)
        cl.enqueue_copy(q, unseen, self._unseen, is_blocking=False)
        q.finish()
        self.kernel_ms = (last.profile.end - first.profile.start) * 1e-6
        return planes[:, :count], int(unseen[0])

    def _upload(
        self, points: np.ndarray, pixels_buf: cl.Buffer, depth: np.ndarray, masks: Sequence[np.ndarray]
    ) -> None:
        """Enqueue the frame's copies (the points, the depth and the silhouettes) and clear the
        z-buffer and the unseen count; the arrays must live until the queue finishes."""
        q = self.rt.queue
        cl.enqueue_copy(q, self._depth, depth, is_blocking=False)
        cl.enqueue_copy(q, pixels_buf, points, is_blocking=False)
        for offset, mask in zip(self._mask_offsets[:-1], masks, strict=True):
            cl.enqueue_copy(q, self._masks, mask, dst_offset=int(offset), is_blocking=False)
        cl.enqueue_fill_buffer(q, self._zbuffer, INFINITE_BITS, 0, self._zbuffer_bytes)
        cl.enqueue_fill_buffer(q, self._unseen, np.zeros(1, np.int32), 0, 4)

    def _run(
        self, count: int, padded: int, pixels_buf: cl.Buffer, colours_buf: cl.Buffer, views: list[cl.Buffer]
    ) -> tuple[cl.Event, cl.Event]:
        """Enqueue the splat, the 3 × 3 minimum and the texture over the ``padded`` points, of
        which the first ``count`` are the frame's; their first and last events."""
        q = self.rt.queue
        groups = (padded // self.lanes,)
        local = (WORK_GROUP,)
        first = self._splat(
            q, groups, local, pixels_buf, self._depth, self._geometry, self._table, self._zbuffer
        )
        self._erode(q, self._erode_size, None, self._table, self._zbuffer, self._front)
        last = self._texture(
            q,
            groups,
            local,
            np.int32(count),
            pixels_buf,
            self._depth,
            self._geometry,
            self._table,
            self._masks,
            self._front,
            colours_buf,
            self._unseen,
            *views,
            *[self._unused] * (MAX_VIEWS - len(views)),
        )
        return first, last

    def _buffers(self, padded: int) -> tuple[cl.Buffer, cl.Buffer]:
        """The per-point buffers, grown (and kept) for the frame's point count."""
        if self._capacity < padded or self._pixels is None or self._colours is None:
            self._capacity = padded + padded // 4
            mf, ctx = cl.mem_flags, self.rt.context
            self._pixels = cl.Buffer(ctx, mf.READ_ONLY, 4 * self._capacity)
            self._colours = cl.Buffer(ctx, mf.WRITE_ONLY, 12 * self._capacity)
        return self._pixels, self._colours
