"""One subject frame on the device from depth to the wall's 8-bit frame: the live loop's chain.

    upload depth, mask, texture → depth (bilateral on log depth, or masked) → normals, compacted
    → relight → tone map → download the 8-bit frame and the validity mask

Every step is a kernel on one in-order queue and nothing comes back to the host between them:
``normals_compact`` (normals.cl) writes only the pixels with a normal, in the planes
``relight.cl`` reads, and ``tonemap.cl`` writes their 8-bit codes into a frame whose
background was filled once. Nothing is waited for when a frame is submitted
(:meth:`SubjectChain.shade`, :meth:`SubjectChain.output`); :meth:`ChainFrame.wait` waits for
its downloads, so the host can read and submit the next frame while the device works on this
one. The queue runs one frame's commands after the last's, so one set of device buffers serves
every frame.

It takes arrays and numbers only; :mod:`station.subject.device_shading` drives it from a
scene. The float64 twins of its steps are :func:`station.subject.normals.bilateral_depth_reference`,
the stencils of :mod:`station.subject.normals`, :func:`station.subject.phong.phong` and
:func:`station.subject.tonemap.tonemap_srgb8`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from station.kernels.normals import LANES, padded_layout, stencil_options
from station.kernels.relight import RelightKernel
from station.kernels.runtime import Runtime

__all__ = ["ChainBuild", "ChainFrame", "SubjectChain"]

STAGES = ("upload", "depth", "normals", "relight", "tonemap", "download")
"""The chain's steps, for their device milliseconds (:attr:`ChainFrame.device_ms`)."""
MISSING_LOG_DEPTH = -1.0e4
"""depth_filter.cl's log depth of a pixel without depth (its fill value)."""
ROW_GROUP = (8, 4)
"""Work-group of the kernels over rows of eight-pixel groups (and of the per-pixel ones):
left to PoCL, a group came out one work-item wide, 20× slower for the tone map."""
LINE_GROUP = 256
"""Work-group of the kernels over compacted pixels."""


def _cover(size: tuple[int, ...], group: tuple[int, ...]) -> tuple[int, ...]:
    """``size`` rounded up to whole work-groups (the kernels skip the items past the image)."""
    return tuple(-(-n // g) * g for n, g in zip(size, group, strict=True))


@dataclass(frozen=True)
class ChainBuild:
    """What the chain compiles in: the normals' stencil and whether the depth is smoothed first."""

    method: str
    """The stencil (``four``, ``eight``, ``adaptive``; :data:`station.kernels.normals.KERNEL_METHODS`)."""
    edge_threshold: float
    curvature: float
    smooth: bool
    """The bilateral filter on log depth before the stencil (the ``smoothed`` method)."""
    radius_px: int
    space_px: float
    range_log: float


@dataclass
class ChainFrame:
    """A submitted frame: its downloads (filled once :meth:`wait` returns) and its events."""

    srgb8: np.ndarray
    """(H, W, 3) uint8, the background black."""
    valid: np.ndarray
    """(H, W) uint8, 1 where the pixel had a normal and was relit."""
    counters: np.ndarray
    """[pixels relit, values that were not finite]."""
    linear: np.ndarray | None
    """(H, W, 3) float32 linear radiance, where it was asked for."""
    events: dict[str, list[cl.Event]]
    inputs: tuple[np.ndarray, ...]
    """The host arrays its uploads read, kept alive until they are done."""

    def until(self, stage: str) -> None:
        """Until the frame's ``stage`` (one of :data:`STAGES`) is done on the device."""
        cl.wait_for_events(self.events[stage])

    def wait(self) -> None:
        """Until the frame's downloads are done."""
        cl.wait_for_events(self.events["download"])
        self.inputs = ()

    @property
    def pixels(self) -> int:
        return int(self.counters[0])

    @property
    def nonfinite(self) -> int:
        return int(self.counters[1])

    @property
    def device_ms(self) -> dict[str, float]:
        """Milliseconds of each step on the device (after :meth:`wait`), from the queue's profile."""
        return {
            stage: sum((event.profile.end - event.profile.start) * 1e-6 for event in events)
            for stage, events in self.events.items()
        }


class SubjectChain:
    """The device-side chain for one build and relight kernel; its buffers are made for the
    first frame's size and again when the size changes."""

    def __init__(self, rt: Runtime, build: ChainBuild, relight: RelightKernel) -> None:
        self.rt, self.build, self.relight = rt, build, relight
        self._shape: tuple[int, int] | None = None
        self._events: dict[str, list[cl.Event]] = {}
        self._inputs: tuple[np.ndarray, ...] = ()

    def _allocate(self, height: int, width: int) -> None:
        """The programs and buffers for frames of ``height`` × ``width``."""
        b, lanes = self.build, self.relight.lanes
        row, pitch = padded_layout(width)
        self._stride = stride = -(-height * width // lanes) * lanes
        self._build(width, row, pitch)
        ctx, q = self.rt.context, self.rt.queue

        def buffer(nbytes: int, fill: np.generic | None = None) -> cl.Buffer:
            buf = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, max(nbytes, 4))
            if fill is not None:
                cl.enqueue_fill_buffer(q, buf, np.array([fill]), 0, max(nbytes, 4))
            return buf

        pixels, planes = height * width, 3 * (1 + self.relight.uses_view + self.relight.build.texture)
        log_rows = height + 2 * b.radius_px
        self._depth_in, self._mask_in = buffer(4 * pixels), buffer(pixels)
        self._texture_in = buffer(12 * pixels)
        self._logz = buffer(4 * log_rows * (row + 2 * b.radius_px), np.float32(MISSING_LOG_DEPTH))
        self._depth = buffer(4 * ((height + 2) * pitch + LANES), np.float32(np.nan))  # the border stays NaN
        self._pixels, self._index = buffer(4 * planes * stride), buffer(4 * stride)
        self._linear_planes = buffer(12 * stride)
        # Black and invalid to begin with; each frame then changes only the pixels that changed.
        self._valid, self._srgb = buffer(pixels + LANES, np.uint8(0)), buffer(3 * pixels, np.uint8(0))
        self._counters = buffer(8)
        self._linear_frame: cl.Buffer | None = None
        self._groups = _cover((row // LANES, height), ROW_GROUP)
        self._row_items = row // LANES
        self._log_grid = _cover((width + 2 * b.radius_px, log_rows), ROW_GROUP)
        self._line = _cover((stride,), (LINE_GROUP,))
        self._vectors = _cover((stride // lanes,), (LINE_GROUP // lanes,))
        q.finish()
        self._shape = (height, width)

    def _build(self, width: int, row: int, pitch: int) -> None:
        """The chain's kernels for images ``width`` wide (the pixel planes' stride set)."""
        b, rt = self.build, self.rt
        options = (
            *stencil_options(b.method, b.edge_threshold, b.curvature, width),
            f"-DSTRIDE={self._stride}",
            f"-DVIEW_PLANES={int(self.relight.uses_view)}",
            f"-DALBEDO_PLANES={int(self.relight.build.texture)}",
        )
        self._normals = cl.Kernel(rt.program("normals.cl", options), "normals_compact")
        depth_options = (
            f"-DSMOOTH={int(b.smooth)}",
            f"-DRADIUS={b.radius_px}",
            f"-DSPACE={b.space_px!r}f",
            f"-DRANGE={b.range_log!r}f",
            f"-DPITCH={pitch}",
            f"-DLOG_PITCH={row + 2 * b.radius_px}",
        )
        program = rt.program("depth_filter.cl", depth_options)
        names = ("log_depth", "smooth_depth") if b.smooth else ("mask_depth",)
        self._depth_kernels = [cl.Kernel(program, name) for name in names]
        tonemap = rt.program("tonemap.cl", (f"-DLANES={self.relight.lanes}",), prelude=("lanes.cl",))
        self._tonemap, self._scatter = cl.Kernel(tonemap, "tonemap"), cl.Kernel(tonemap, "scatter_linear")

    def shade(
        self,
        depth_m: np.ndarray,
        mask: np.ndarray,
        texture_rgb: np.ndarray,
        lens: tuple[float, float, float, float],
    ) -> None:
        """Enqueue one frame up to its relit pixels: depth (H, W) metres (NaN = none), the
        source's mask (H, W) bool, the linear texture (H, W, 3) and the pinhole ``lens`` (fx, fy,
        cx, cy). The relight kernel's lights and maps must be set; nothing is waited for."""
        height, width = depth_m.shape
        if self._shape != (height, width):
            self._allocate(height, width)
        q = self.rt.queue
        depth = np.ascontiguousarray(depth_m, np.float32)
        valid_in = np.ascontiguousarray(mask, np.bool_).view(np.uint8)
        texture = np.ascontiguousarray(texture_rgb, np.float32)
        self._inputs = (depth, valid_in, texture)
        ev: dict[str, list[cl.Event]] = {stage: [] for stage in STAGES}
        for buf, host in ((self._depth_in, depth), (self._mask_in, valid_in), (self._texture_in, texture)):
            ev["upload"].append(cl.enqueue_copy(q, buf, host, is_blocking=False))
        w, h = np.int32(width), np.int32(height)
        if self.build.smooth:
            log_kernel, smooth_kernel = self._depth_kernels
            ev["depth"].append(
                log_kernel(q, self._log_grid, ROW_GROUP, self._depth_in, self._mask_in, w, h, self._logz)
            )
            ev["depth"].append(smooth_kernel(q, self._groups, ROW_GROUP, self._logz, w, h, self._depth))
        else:
            (mask_kernel,) = self._depth_kernels
            ev["depth"].append(
                mask_kernel(q, self._groups, ROW_GROUP, self._depth_in, self._mask_in, w, h, self._depth)
            )
        ev["normals"].append(cl.enqueue_fill_buffer(q, self._counters, np.zeros(1, np.int32), 0, 8))
        fx, fy, cx, cy = (np.float32(value) for value in lens)
        outputs = (self._counters, self._pixels, self._index, self._valid, self._srgb)
        rows = ((self._row_items, height), (self._row_items, 1))
        ev["normals"].append(
            self._normals(q, *rows, self._depth, fx, fy, cx, cy, w, h, self._texture_in, *outputs)
        )
        ev["relight"].append(
            self.relight.enqueue(q, self._stride, self._counters, self._pixels, self._linear_planes)
        )
        self._events = ev

    def compact_linear(self) -> np.ndarray:
        """The shaded frame's relit pixels (N, 3) float32, in the chain's order (waits)."""
        return self._compacted(self._linear_planes)

    def _compacted(self, planes_buf: cl.Buffer) -> np.ndarray:
        """The first three planes of ``planes_buf`` over the frame's relit pixels, as (N, 3) (waits)."""
        q = self.rt.queue
        counters = np.empty(2, np.int32)
        cl.enqueue_copy(q, counters, self._counters)
        planes = np.empty((3, self._stride), np.float32)
        cl.enqueue_copy(q, planes, planes_buf)
        return planes[:, : int(counters[0])].T

    def output(self, exposure: float, linear: bool = False) -> ChainFrame:
        """Enqueue the shaded frame's tone map at ``exposure`` and its downloads (and the linear
        frame's, with ``linear``); nothing is waited for."""
        q = self.rt.queue
        height, width = self._shape or (0, 0)
        ev = self._events
        stride = np.int32(self._stride)
        relit = (self._counters, stride, self._linear_planes, self._index)
        vectors = (self._vectors, (LINE_GROUP // self.relight.lanes,))
        ev["tonemap"].append(self._tonemap(q, *vectors, *relit, np.float32(exposure), self._srgb))
        frame = ChainFrame(
            srgb8=np.empty((height, width, 3), np.uint8),
            valid=np.empty((height, width), np.uint8),
            counters=np.empty(2, np.int32),
            linear=np.empty((height, width, 3), np.float32) if linear else None,
            events=ev,
            inputs=self._inputs,
        )
        downloads = ev["download"]
        if frame.linear is not None:
            if self._linear_frame is None:
                self._linear_frame = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE, frame.linear.nbytes)
            ev["tonemap"].append(
                cl.enqueue_fill_buffer(q, self._linear_frame, np.zeros(1, np.float32), 0, frame.linear.nbytes)
            )
            ev["tonemap"].append(self._scatter(q, self._line, (LINE_GROUP,), *relit, self._linear_frame))
            downloads.append(cl.enqueue_copy(q, frame.linear, self._linear_frame, is_blocking=False))
        for host, buf in (
            (frame.srgb8, self._srgb),
            (frame.valid, self._valid),
            (frame.counters, self._counters),
        ):
            downloads.append(cl.enqueue_copy(q, host, buf, is_blocking=False))
        q.flush()
        self._events, self._inputs = {}, ()
        return frame

    def normals(self) -> tuple[np.ndarray, np.ndarray]:
        """The last frame's unit normals (H, W, 3) float32 (NaN where none) and its smoothed or
        masked depth (H, W) float32, for a contact sheet (waits; the next frame overwrites them)."""
        q = self.rt.queue
        height, width = self._shape or (0, 0)
        compacted = self._compacted(self._pixels)  # the normal is the first three planes
        index = np.empty(self._stride, np.int32)
        pitch = padded_layout(width)[1]
        padded = np.empty((height + 2) * pitch + LANES, np.float32)
        cl.enqueue_copy(q, index, self._index)
        cl.enqueue_copy(q, padded, self._depth)
        normals = np.full((height * width, 3), np.nan, np.float32)
        normals[index[: len(compacted)]] = compacted
        depth = padded[: (height + 2) * pitch].reshape(height + 2, pitch)[1 : height + 1, 1 : width + 1]
        return normals.reshape(height, width, 3), depth.copy()
