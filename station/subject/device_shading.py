"""Normals, relight and tone map of a subject frame without leaving the OpenCL device.

The live loop's default path when both stages run on OpenCL: one chain of kernels per frame
(:mod:`station.kernels.subject_chain`), submitted without waiting, so the host reads and
submits the next frame while the device shades this one. It computes what
:class:`~station.subject.normals.NormalsStage`, :class:`~station.subject.relight.RelightStage`
and :func:`~station.subject.tonemap.tonemap_srgb8` compute one after the other on the host
(``tests/subject/test_device_shading.py`` holds it to them and to their float64 references).
The tone map's exposure, when not given, is fixed from the frame's own relit pixels
(:func:`~station.subject.tonemap.auto_exposure`): the first frame of a run, waited for.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.products import Lighting, NormalMap
from station.core.timing import StageTimes
from station.kernels.runtime import runtime
from station.kernels.subject_chain import ChainBuild, ChainFrame, SubjectChain
from station.subject.normals import (
    ADAPTIVE_CURVATURE,
    SMOOTHING_RADIUS_PX,
    SMOOTHING_RANGE,
    SMOOTHING_SPACE_PX,
    NormalsStage,
    points32,
)
from station.subject.relight import RelightStage
from station.subject.shaded import ShadedFrame
from station.subject.tonemap import auto_exposure

__all__ = ["DeviceShaded", "DeviceShading"]


class DeviceShading:
    """SubjectFrame + Lighting → :class:`ShadedFrame` on the OpenCL device, for the settings of
    a normals and a relight stage (both on the ``opencl`` backend)."""

    def __init__(self, normals: NormalsStage, relight: RelightStage, times: StageTimes) -> None:
        self.relight, self.times = relight, times
        self.build = ChainBuild(
            method=normals.stencil,
            edge_threshold=normals.settings.edge_threshold,
            curvature=ADAPTIVE_CURVATURE,
            smooth=normals.smooth,
            radius_px=SMOOTHING_RADIUS_PX,
            space_px=SMOOTHING_SPACE_PX,
            range_log=SMOOTHING_RANGE,
        )
        self._chains: dict[int, SubjectChain] = {}

    def submit(
        self, frame: SubjectFrame, lighting: Lighting, exposure: float | None, linear: bool = False
    ) -> DeviceShaded:
        """Enqueue one frame (waited for only when ``exposure`` is None); ``linear``: the wall
        wants the linear frame too."""
        self.relight.check(lighting.lights)
        phong = self.relight.opencl(lighting.lights, lighting.specular)
        kernel = phong.bind(lighting.lights, self.relight.rotation, lighting.specular)
        chain = self._chains.get(id(phong))
        if chain is None:
            chain = self._chains[id(phong)] = SubjectChain(runtime(self.relight.device), self.build, kernel)
        k = frame.intrinsics
        chain.shade(frame.depth_m, frame.mask, frame.texture_rgb, (k.fx, k.fy, k.cx, k.cy))
        if exposure is None:
            exposure = auto_exposure(chain.compact_linear())
        return DeviceShaded(chain, chain.output(exposure, linear), frame, exposure, self.times)


class DeviceShaded:
    """A frame submitted to the device (:class:`~station.subject.shaded.Shading`)."""

    def __init__(
        self,
        chain: SubjectChain,
        pending: ChainFrame,
        frame: SubjectFrame,
        exposure: float,
        times: StageTimes,
    ) -> None:
        self._chain, self._pending, self._frame = chain, pending, frame
        self.exposure, self._times = exposure, times
        self._done: ShadedFrame | None = None

    def result(self) -> ShadedFrame:
        if self._done is None:
            pending = self._pending
            pending.wait()
            for stage, ms in pending.device_ms.items():
                if ms > 0:
                    self._times.add(stage, ms)
            if pending.nonfinite:
                raise StationError(
                    f"relighting produced NaN or inf at {pending.nonfinite} pixels; "
                    "check the lights and material"
                )
            mask = pending.valid.view(np.bool_)
            self._done = ShadedFrame(pending.srgb8, mask, pending.linear, self.exposure)
        return self._done

    @property
    def events(self) -> dict[str, list[cl.Event]]:
        """The frame's OpenCL events by chain stage (profiled: a benchmark's device times)."""
        return self._pending.events

    def until_overlap(self) -> None:
        """Until this frame's relight is done: the ~0.5 ms of tone map and download left on the
        device (512², here) then cover the next frame's read and submit (~0.4 ms). Waiting for
        its normals instead gave the same fps and 1.2 ms more latency (p50 8.5 against 7.3 ms)."""
        self._pending.until("relight")

    def normal_map(self) -> NormalMap:
        normals, depth = self._chain.normals()
        valid = np.all(np.isfinite(normals), axis=-1)
        return NormalMap(normals, valid, points32(depth, self._frame.intrinsics), self._frame.sequence)
