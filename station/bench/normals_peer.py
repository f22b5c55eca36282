"""The live loop's normals on the device against OpenCV's RgbdNormals, in the same process.

The device figure is the chain's own part of a frame (:mod:`station.kernels.subject_chain`),
from the queue's profile: the depth and mask uploaded, the depth masked (or smoothed, for
``smoothed``), and the stencil with its compaction, which also writes the albedo planes the
relight reads (more than OpenCV makes). OpenCV's figure is its whole stage on the host:
``cv2.depthTo3d`` for the points it needs, then ``apply``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np

from station.core.envmap import latlong_solid_angles
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import EnvironmentMap, Lighting
from station.core.timing import StageTimes
from station.subject.device_shading import DeviceShading
from station.subject.normals import NormalsSettings, NormalsStage
from station.subject.relight import RelightSettings, RelightStage

__all__ = ["normals_against_opencv"]

METHODS = ("four", "eight", "smoothed")
NORMALS_STAGES = ("depth", "normals")
WARM_UP = 3
"""Runs left out at the start of each block: the OpenCL builds, first touches, caches."""
ROUNDS = 3


def _one_light() -> Lighting:
    """A light set the chain can relight with (its time is not counted here)."""
    env = EnvironmentMap(np.ones((4, 8, 3), np.float32), np.ones((4, 8), bool), latlong_solid_angles(8, 4), 0)
    lights = LightSet(np.array([[0.0, 0.0, 1.0]]), np.ones((1, 3)), np.array([1.0]))
    return Lighting(None, env, lights)


def _device(frame: SubjectFrame, method: str) -> Callable[[], float]:
    """One run of the chain's normals, timed on the device (a diffuse-only material: no view
    planes)."""
    stage = RelightStage(Material(ks=0.0), RelightSettings(diffuse="lights", specular="lights"))
    device = DeviceShading(NormalsStage(NormalsSettings(method)), stage, StageTimes())
    lighting = _one_light()

    def run() -> float:
        shading = device.submit(frame, lighting, 1.0)
        shading.result()
        events = shading.events
        counted = [*events["upload"][:2], *(event for name in NORMALS_STAGES for event in events[name])]
        return sum((event.profile.end - event.profile.start) * 1e-6 for event in counted)

    return run


def _opencv(frame: SubjectFrame) -> Callable[[], float]:
    """One run of OpenCV's whole CROSS_PRODUCT stage, timed on the host."""
    k = frame.intrinsics
    height, width = frame.depth_m.shape
    matrix = np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]])
    method = cv2.RgbdNormals_RGBD_NORMALS_METHOD_CROSS_PRODUCT
    estimator = cv2.RgbdNormals.create(height, width, cv2.CV_32F, matrix, 5, 0, method)
    estimator.cache()
    depth = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float32)

    def run() -> float:
        start = time.perf_counter()
        estimator.apply(cv2.depthTo3d(depth, matrix))
        return (time.perf_counter() - start) * 1e3

    return run


def normals_against_opencv(frame: SubjectFrame, repeats: int) -> list[tuple[str, str]]:
    """Rows (method, median ms) of ours on the device and OpenCV's CROSS_PRODUCT on ``frame``.

    Each runs ``repeats`` times in a block, after warm-up runs, and the blocks go round
    ``ROUNDS`` times: this machine is shared, so a slow moment falls on all alike, while within
    a block each keeps its caches warm (run in turn, one run each, OpenCV took 2.4–2.9 ms
    against 1.0–1.7 ms in blocks).
    """
    runs = {f"{method} (device)": _device(frame, method) for method in METHODS}
    runs["cv2 CROSS_PRODUCT (depthTo3d + apply)"] = _opencv(frame)
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(ROUNDS):
        for name, run in runs.items():
            block = [run() for _ in range(repeats + WARM_UP)]
            times[name] += block[WARM_UP:]
    return [(name, f"{statistics.median(values):.2f}") for name, values in times.items()]
