"""The visual hull's texture: each virtual pixel's colour blended from the rig's views that see
its hull point (the view-dependent texturing of Matusik, Buehler, Raskar, Gortler & McMillan
2000, "Image-Based Visual Hulls", weighted as in Buehler, Bosse, McMillan, Gortler & Cohen 2001,
"Unstructured Lumigraph Rendering").

For a virtual pixel with depth, X is the point at that z-depth on its ray
(:mod:`station.subject.hull.projection`). View k *sees* X when X lies at least ``NEAR_M`` in
front of camera k, every pixel that X's bilinear sample in view k weighs is on its silhouette,
and no hull lies between X and camera k. The ``views`` nearest in angle among the views that see
X are blended with the Unstructured Lumigraph's k-nearest weights
(:mod:`station.subject.hull.blending`, which gives the footprint test and the weights). Whether
hull lies between X and camera k is one of :data:`VISIBILITY_METHODS`
(:mod:`station.subject.hull.visibility`): ``segment``, the float64 reference, samples the
segment from X to the camera against every other view's cone; ``zbuffer``, the stage's default,
after Matusik et al. 2000, tests X against a z-buffer of the virtual view's own hull points in
each camera, and its normal against the camera. A point that no view sees takes the colour of
the view nearest in angle among those whose image it lies in, whatever the silhouettes and the
hull say, and is counted (:attr:`HullTextureStage.unseen_px`): on a sphere ringed by 8 cameras
these are the poles, which every camera sees edge-on (1.6% of its pixels).

Backends (``TextureSettings.backend``): ``opencl``, the default, runs ``zbuffer`` in
``kernels/hull_texture.cl`` (float32; its own splat with atomic_min, 3 × 3 minimum and blend,
exactly bilinear where ``cv2.remap`` rounds to 1/32 pixel), and ``numpy`` either visibility
(float32). On the fake rig the kernel is within 1e-5 of the numpy stage at nearly every point
and differs from the float64 reference exactly as the numpy stage does
(``tests/kernels/test_hull_texture_kernel.py``).

Cost for 80,000 subject pixels of a 512² frame and 8 views of 640×480 on this 2-core machine:
``opencl`` about 7 ms on PoCL 3.1 (splat 1.6, minimum 0.8, blend 2.2, the transfers and the
host's compaction and scatter about 2; its program builds in 0.6 s once); ``numpy`` about 80 ms,
most of it in per-view passes over the points (z-buffers 30%, projection, footprints, penalties,
weights and sampling 10% each).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import DTypeLike

from station.core.errors import StationError
from station.core.registry import BACKENDS, check_choice
from station.core.rig import Rig
from station.kernels.hull_texture import MAX_VIEWS, TextureBuild, TextureKernel
from station.kernels.runtime import runtime
from station.subject.hull.blending import FOOTPRINT_WEIGHT, MIN_PENALTY_RAD, blend_colours, on_silhouettes
from station.subject.hull.cones import NEAR_M
from station.subject.hull.depth import ray_geometry
from station.subject.hull.projection import Optics, hull_points
from station.subject.hull.silhouettes import Views
from station.subject.hull.visibility import MAX_SLOPE, NORMAL_EDGE, SLOPE_REACH_CELLS, VISIBILITY_METHODS

__all__ = ["HullTextureStage", "TextureSettings", "hull_texture_reference"]


@dataclass(frozen=True)
class TextureSettings:
    """How many views are blended and how their visibility is decided."""

    views: int = 3
    """How many of the views that see a point are blended: the nearest in angle."""
    visibility: str = "zbuffer"
    """One of :data:`VISIBILITY_METHODS`; ``segment`` is the float64 reference's."""
    surface_offset_m: float = 0.03
    """Hull nearer than this to X (towards the camera) does not hide it
    (:mod:`station.subject.hull.visibility` says why 3 cm)."""
    segment_step_m: float = 0.01
    """``segment``: the spacing of the samples along the segment from X to the camera."""
    zbuffer_cell_px: int = 2
    """``zbuffer``: camera pixels per z-buffer cell, along each axis."""
    backend: str = "opencl"
    """Where the stage runs, one of :data:`~station.core.registry.BACKENDS`: ``kernels/hull_texture.cl``
    (``zbuffer`` visibility only) or numpy (either), both float32; the float64 reference is
    :func:`hull_texture_reference`."""

    def __post_init__(self) -> None:
        if not (isinstance(self.views, int) and self.views >= 1):
            raise StationError(f"texture views={self.views!r} must be a whole number of at least 1")
        VISIBILITY_METHODS.check(self.visibility)
        if not self.surface_offset_m >= 0:
            raise StationError(f"texture surface_offset_m={self.surface_offset_m} must not be negative")
        if not self.segment_step_m > 0:
            raise StationError(f"texture segment_step_m={self.segment_step_m} must be positive")
        if not (isinstance(self.zbuffer_cell_px, int) and self.zbuffer_cell_px >= 1):
            raise StationError(f"texture zbuffer_cell_px={self.zbuffer_cell_px!r} must be a whole number ≥ 1")
        check_choice("texture backend", self.backend, BACKENDS)


def hull_texture_reference(
    rig: Rig, views: Views, depth_m: np.ndarray, settings: TextureSettings | None = None
) -> np.ndarray:
    """The texture (virtual H, W, 3) float64 linear RGB, 0 where no depth, in float64 and with
    ``segment`` visibility whatever the settings say (the module docstring)."""
    optics = Optics.of(rig, np.float64)
    texture, _ = _blend(optics, views, depth_m, settings or TextureSettings(), "segment")
    return texture


class HullTextureStage:
    """Views and the hull's depth → texture (virtual H, W, 3) float32 linear RGB, 0 where no
    depth, in float32 with the settings' visibility, on the settings' backend; :attr:`unseen_px`
    counts the last frame's points that no view sees."""

    name = "hull texture"

    def __init__(
        self,
        rig: Rig,
        settings: TextureSettings | None = None,
        *,
        device: str | None = None,
        lanes: int | None = None,
    ) -> None:
        """``device`` picks the OpenCL device (:func:`~station.kernels.runtime.runtime`) and
        ``lanes`` the kernel's points per work-item (None: the device's, 16 on AVX-512, else 8)."""
        self.rig = rig
        self.settings = s = settings or TextureSettings()
        self.unseen_px = 0
        self._optics: Optics | None = None
        self.kernel: TextureKernel | None = None
        """The OpenCL kernel (None on the numpy backend); its ``kernel_ms`` times the last call."""
        if s.backend == "numpy":
            self._optics = Optics.of(rig, np.float32)
        elif s.visibility != "zbuffer":
            raise StationError(
                f"the opencl texture judges visibility by z-buffer only, not {s.visibility!r}; "
                "run that on the numpy backend"
            )
        elif len(rig.cameras) > MAX_VIEWS:
            raise StationError(
                f"the opencl texture takes at most {MAX_VIEWS} cameras, not {len(rig.cameras)}; "
                "use the numpy backend"
            )
        else:
            self.kernel = _texture_kernel(rig, s, device, lanes)

    def __call__(self, views: Views, depth_m: np.ndarray) -> np.ndarray:
        if self._optics is not None:
            texture, self.unseen_px = _blend(
                self._optics, views, depth_m, self.settings, self.settings.visibility
            )
            return texture
        assert self.kernel is not None
        lens = self.rig.virtual.intrinsics
        depth, pixels = _checked(self.rig, views, depth_m, np.float32)
        planes, self.unseen_px = self.kernel(pixels, depth, views.silhouettes, views.colours)
        texture = np.zeros((lens.height, lens.width, 3), np.float32)
        for channel, plane in enumerate(planes):
            texture.reshape(-1, 3)[:, channel][pixels] = plane
        return texture


def _texture_kernel(
    rig: Rig, settings: TextureSettings, device: str | None, lanes: int | None
) -> TextureKernel:
    """``kernels/hull_texture.cl`` built for the rig and the settings, its geometry uploaded: the
    virtual rays and their images in the views are the depth's (:func:`ray_geometry`)."""
    virtual = rig.virtual
    centre, pixel_to_offset, view_offsets, view_homographies = ray_geometry(rig)
    cameras = rig.cameras
    build = TextureBuild(
        views=len(cameras),
        blend=settings.views,
        size=(virtual.intrinsics.width, virtual.intrinsics.height),
        cell_px=settings.zbuffer_cell_px,
        near_m=NEAR_M,
        footprint=FOOTPRINT_WEIGHT,
        surface_offset_m=settings.surface_offset_m,
        slope_reach_cells=SLOPE_REACH_CELLS,
        max_slope=MAX_SLOPE,
        min_penalty_rad=MIN_PENALTY_RAD,
        normal_edge=NORMAL_EDGE,
    )
    return TextureKernel(
        runtime(device),
        build,
        pixel_to_offset=pixel_to_offset,
        view_homographies=view_homographies,
        view_offsets=view_offsets,
        view_centres=np.stack([c.pose.centre_m - centre for c in cameras]),
        focals_px=np.array([min(c.intrinsics.fx, c.intrinsics.fy) for c in cameras]),
        sizes=np.array([(c.intrinsics.width, c.intrinsics.height) for c in cameras]),
        lanes=lanes,
    )


def _blend(
    optics: Optics, views: Views, depth_m: np.ndarray, settings: TextureSettings, visibility: str
) -> tuple[np.ndarray, int]:
    """The blended texture (H, W, 3) in the optics' float type, and how many of its points no
    view sees."""
    lens = optics.rig.virtual.intrinsics
    dtype = optics.directions.dtype
    geometry = hull_points(optics, *_checked(optics.rig, views, depth_m, dtype))
    texture = np.zeros((lens.height, lens.width, 3), dtype)
    if not geometry.rows.size:
        return texture, 0
    seen = VISIBILITY_METHODS.call(
        visibility,
        views,
        geometry,
        on_silhouettes(views, geometry),
        surface_offset_m=settings.surface_offset_m,
        segment_step_m=settings.segment_step_m,
        zbuffer_cell_px=settings.zbuffer_cell_px,
    )
    colour, unseen = blend_colours(views, geometry, seen, settings.views)
    texture[geometry.rows, geometry.cols] = colour
    return texture, unseen


def _checked(rig: Rig, views: Views, depth_m: np.ndarray, dtype: DTypeLike) -> tuple[np.ndarray, np.ndarray]:
    """``depth_m`` in ``dtype`` and the flat indices of its pixels with depth, after checking it
    and the views against the rig (a sentence for the first thing wrong)."""
    lens = rig.virtual.intrinsics
    depth = np.asarray(depth_m)
    if depth.shape != (lens.height, lens.width):
        shape = "×".join(map(str, depth.shape[::-1]))
        raise StationError(
            f"the hull's depth is {shape}, not the virtual camera's {lens.width}×{lens.height}"
        )
    if len(views.colours) != len(rig.cameras):
        raise StationError(f"the rig has {len(rig.cameras)} cameras but {len(views.colours)} views came")
    for camera, colours, mask in zip(rig.cameras, views.colours, views.silhouettes, strict=True):
        size = (camera.intrinsics.height, camera.intrinsics.width)
        if colours.shape != (*size, 3) or mask.shape != size:
            raise StationError(
                f"camera {camera.name!r}: its view is {colours.shape[1]}×{colours.shape[0]}, "
                f"not the camera's {size[1]}×{size[0]}"
            )
        if mask.dtype != bool:
            raise StationError(f"camera {camera.name!r}: its silhouette must be bool, not {mask.dtype}")
    depth = depth.astype(dtype, copy=False)
    pixels = np.flatnonzero(~np.isnan(depth))
    z = depth.ravel()[pixels]
    if not np.all(np.isfinite(z) & (z > 0)):
        raise StationError("the hull's depth must be positive and finite metres, or NaN where there is none")
    return depth, pixels
