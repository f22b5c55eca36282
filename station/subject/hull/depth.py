"""The visual hull's depth in the virtual camera (Matusik, Buehler, Raskar, Gortler and McMillan
2000, "Image-Based Visual Hulls"): for each pixel of the virtual camera, the z-depth of the first
point along its ray that lies inside every view's silhouette cone.

Definitions, shared by the float64 reference and the kernel so that they can agree:

- The ray through virtual pixel (x, y) (OpenCV: the centre of pixel (i, j) is at (i, j)) is
  X(t) = C + t · d with d = Rᵀ K⁻¹ (x, y, 1), so the point at parameter t has z-depth t in the
  virtual camera. Only its part inside the rig's volume box counts (a slab test): a ray that
  misses the box has no depth, which makes the background free.
- In view k the ray is the line h(t) = a_k + t · H_k (x, y, 1) of homogeneous pixels: the point
  projects to (h₀ / h₂, h₁ / h₂), and h₂ is its z in view k.
- A point is inside view k's cone when it lies at least ``NEAR_M`` in front of camera k and its
  nearest pixel, (⌊u + ½⌋, ⌊v + ½⌋), is a silhouette pixel: the cone is the union of the
  silhouette pixels' square pyramids. A point that projects outside view k's image is outside
  the hull (each view is taken to see all of the volume that counts). So a silhouette that is
  empty in some view leaves no hull at all (all NaN): the person is in none of that camera's
  pixels. Empty in every view, there is nothing to look at, and the stage refuses it.
- The depth is t at the start of the first inside stretch of the ray, NaN where there is none.
  A hull cut by the box has its depth on the box's face.

Both backends walk each ray exactly, from pixel boundary to pixel boundary, in the spirit of the
paper's intervals along the ray's image in each view: at t, a ray that is inside every cone just
past t has met the hull; otherwise, for each view where it is outside, it cannot be inside before
that view's image of it leaves its current pixel, so it moves on to the latest of those exits
over the outside views. No entry can be skipped, and the depth is a pixel boundary's crossing
itself, not a sample: there is no step size or refinement to choose. What is missed is only a
piece of hull thinner along the ray than where the walk tests past a boundary (``probe``).

The float64 reference (:func:`hull_depth_reference`) does just that, vectorised over the rays,
each clipped to the box and to the views' images first; it tests 10⁻⁹ of the depth past a
boundary. The OpenCL kernel (``kernels/hull.cl``, float32, with the probe
:data:`station.kernels.hull.PROBE`, 4 × 10⁻⁶) clips each ray to the box and, per view, to the
cone of the silhouette's bounding box (linear inequalities in t), so most rays off the body
never take a step, and it moves faster far from the body with a distance field: on the
bounding box, each pixel's chessboard distance D to the nearest silhouette pixel (as bytes,
from OpenCV on the host). A point whose nearest pixel has D ≥ 2 cannot enter that view's cone
before its image has moved D − 1 pixels (chessboard, a lower bound of the Euclidean distance),
and the t of that is closed-form, since the image of a line is a projective function of t.

Why this method (measured on PoCL 3.1, 2 cores, a 512² view of a body covering 35% of it, 8
views of 640 × 480): a uniform sampling with bisection, at any step, misses thin pieces of hull
(at the steps of pixelated silhouettes: an eighth of a pixel against a thirtieth differed on 8
of 4k pixels by up to 5 cm), which the walk cannot; without the field the kernel took 9.0 ms
instead of 5.5; the 4 × 4 tiles of lanes and the AVX-512 gather of the field (hull.cl) took 8%
and 40% off.

Cost model (per frame, N views, virtual W × H): the host finds N bounding boxes and distance
transforms on them (~0.14 ms a view) and uploads them as bytes (a few hundred kB); the kernel
does ~10 flops for a ray off the box, ~100 N more to clip one in it (about 2 ms of the 5.5 at
N = 8), and then per step N projections and N byte gathers. Rays through the bounding-box cones
take ~2–3 steps (a long one from the field, one or two across pixel boundaries), and a tile of
16 rays takes as many as its slowest, ~5; so the time grows with N times the body's share of
the image, bound by the gathers and the divisions of each step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.registry import BACKENDS, check_choice
from station.core.rig import Rig
from station.kernels.hull import HullKernel
from station.kernels.runtime import runtime
from station.subject.hull.cones import NEAR_M, box_interval, in_cone

__all__ = [
    "REFERENCE_PROBE",
    "HullDepthSettings",
    "HullDepthStage",
    "depth_kernel",
    "hull_depth_reference",
    "outside_distance_px",
    "ray_geometry",
]

REFERENCE_PROBE = 1e-9
"""Where the reference tests a ray past a pixel boundary, as a fraction of its depth (nm at
metres), so that the test sees the pixel that the ray enters, not the boundary."""
REFERENCE_BEHIND = 1e-6
"""A boundary that the ray's image reaches this fraction of the depth before t (by rounding) is
the one it is on; a root further back is on the projection's other branch: never reached."""


@dataclass(frozen=True)
class HullDepthSettings:
    """Where the hull's depth runs. The walk along each ray is exact (see the
    module docstring), so there is no sampling step or refinement count to set."""

    backend: str = "opencl"
    """One of :data:`~station.core.registry.BACKENDS` (numpy is the float64 reference)."""

    def __post_init__(self) -> None:
        check_choice("hull depth backend", self.backend, BACKENDS)


class HullDepthStage:
    """Silhouettes (one bool mask per rig camera) → the hull's z-depth in the virtual camera,
    on OpenCL (``kernels/hull.cl``, float32) or in the float64 numpy reference."""

    name = "hull depth"

    def __init__(
        self, rig: Rig, settings: HullDepthSettings = HullDepthSettings(), *, device: str | None = None
    ) -> None:
        self.rig = rig
        self.settings = settings
        self.kernel: HullKernel | None = None
        """The OpenCL kernel (None on the numpy backend); its ``kernel_ms`` times the last call."""
        if settings.backend == "opencl":
            self.kernel = depth_kernel(rig, device=device)

    def __call__(self, silhouettes: Sequence[np.ndarray]) -> np.ndarray:
        """z-depth (virtual H, W) float32 metres, NaN where the ray meets no hull, from one bool
        silhouette per rig camera (each the camera's own H × W, already undistorted to the
        pinhole model of its K)."""
        masks = self._checked(silhouettes)
        if not all(mask.any() for mask in masks):  # empty in some view: no hull anywhere
            k = self.rig.virtual.intrinsics
            return np.full((k.height, k.width), np.nan, np.float32)
        if self.kernel is None:
            return hull_depth_reference(self.rig, masks).astype(np.float32)
        fields = [outside_distance_px(mask) for mask in masks]
        return self.kernel([field for field, _ in fields], [origin for _, origin in fields])

    def _checked(self, silhouettes: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The silhouettes as bool arrays, one per camera of its size, else the one-sentence error."""
        cameras = self.rig.cameras
        if len(silhouettes) != len(cameras):
            which = (
                f"none for camera {cameras[len(silhouettes)].name!r}"
                if len(silhouettes) < len(cameras)
                else "more than there are cameras"
            )
            raise StationError(
                f"the rig has {len(cameras)} cameras but {len(silhouettes)} silhouettes came ({which})"
            )
        masks = []
        for camera, silhouette in zip(cameras, silhouettes, strict=True):
            mask = np.asarray(silhouette)
            k = camera.intrinsics
            if mask.dtype != bool:
                raise StationError(
                    f"the silhouette of camera {camera.name!r} must be a bool mask, not {mask.dtype}"
                )
            if mask.shape != (k.height, k.width):
                size = "×".join(map(str, mask.shape[::-1]))
                raise StationError(
                    f"the silhouette of camera {camera.name!r} is {size}, "
                    f"not the camera's {k.width}×{k.height}"
                )
            masks.append(mask)
        if not any(mask.any() for mask in masks):
            raise StationError(
                f"the silhouette is empty in every view (all {len(masks)}), so there is no hull"
            )
        return masks


def ray_geometry(rig: Rig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The virtual rays and their images in the views, float64: the virtual camera's centre C
    (3,), the matrix Rᵀ K⁻¹ (3, 3) taking (x, y, 1) to the ray's direction d (virtual z 1), and
    per view a_k (N, 3) and H_k (N, 3, 3), so that the ray's point at z-depth t projects to the
    homogeneous pixel a_k + t · H_k (x, y, 1) in view k."""
    virtual = rig.virtual
    centre = virtual.pose.centre_m
    pixel_to_ray = virtual.pose.rotation.T @ np.linalg.inv(virtual.matrix)
    view_centres = np.stack([c.matrix @ c.pose.to_camera(centre) for c in rig.cameras])
    view_rays = np.stack([c.matrix @ c.pose.rotation @ pixel_to_ray for c in rig.cameras])
    return centre, pixel_to_ray, view_centres, view_rays


def depth_kernel(rig: Rig, *, device: str | None = None, lanes: int | None = None) -> HullKernel:
    """``kernels/hull.cl`` built for the rig, its geometry (:func:`ray_geometry`) uploaded;
    ``device`` picks the OpenCL device (:func:`~station.kernels.runtime.runtime`) and ``lanes``
    the kernel's pixels per work-item (None: the device's)."""
    centre, pixel_to_ray, view_centres, view_rays = ray_geometry(rig)
    k = rig.virtual.intrinsics
    return HullKernel(
        runtime(device),
        centre=centre,
        pixel_to_ray=pixel_to_ray,
        box_m=(rig.volume_min_m, rig.volume_max_m),
        view_centres=view_centres,
        view_rays=view_rays,
        size=(k.width, k.height),
        near_m=NEAR_M,
        lanes=lanes,
    )


def outside_distance_px(silhouette: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """The kernel's distance field of one view: on the silhouette's bounding box, each pixel's
    chessboard distance to the nearest silhouette pixel (0 on the silhouette, saturated at 255),
    uint8, and the box's top-left pixel (x, y). Every silhouette pixel lies in the box, so the
    distances there are those of the whole image. The silhouette must not be empty."""
    mask = np.ascontiguousarray(silhouette).view(np.uint8)
    x, y, width, height = cv2.boundingRect(mask)
    if width == 0:
        raise ValueError("an empty silhouette has no distance field")
    outside = (mask[y : y + height, x : x + width] == 0).view(np.uint8)
    return cv2.convertScaleAbs(cv2.distanceTransform(outside, cv2.DIST_C, 3)), (x, y)


def hull_depth_reference(
    rig: Rig, silhouettes: Sequence[np.ndarray], *, probe: float = REFERENCE_PROBE
) -> np.ndarray:
    """The hull's z-depth (virtual H, W) float64, NaN where none, by walking each ray from pixel
    boundary to pixel boundary (see the module docstring), testing it ``probe`` of its depth
    past each boundary."""
    k = rig.virtual.intrinsics
    centre, pixel_to_ray, view_centres, view_rays = ray_geometry(rig)
    xs, ys = k.pixel_centres()
    pixels = np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)], axis=-1)
    near, far = box_interval(centre, pixels @ pixel_to_ray.T, rig.volume_min_m, rig.volume_max_m)
    near = np.maximum(near, NEAR_M)
    lines = [(a, pixels @ h.T) for a, h in zip(view_centres, view_rays, strict=True)]
    for (a, b), camera in zip(lines, rig.cameras, strict=True):
        image = camera.intrinsics
        near, far = _view_interval(near, far, a, b, (-0.5, image.width - 0.5, -0.5, image.height - 0.5))
    depth = np.full(xs.size, np.nan)
    rays = np.flatnonzero(near <= far)
    t, far = near[rays], far[rays]
    lines = [(a, b[rays]) for a, b in lines]
    while rays.size:
        inside, ahead = _walk(lines, silhouettes, t, probe)
        depth[rays[inside]] = t[inside]
        going = ~inside & (ahead <= far)
        rays, t, far = rays[going], ahead[going], far[going]
        lines = [(a, b[going]) for a, b in lines]
    return depth.reshape(k.height, k.width)


def _view_interval(
    near: np.ndarray, far: np.ndarray, a: np.ndarray, b: np.ndarray, window: tuple[float, float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """(near, far) cut to where the ray's point lies ``NEAR_M`` in front of the view and projects
    into ``window`` (x_low, x_high, y_low, y_high in pixels): in front of the camera each bound
    is linear in t, α + t · β ≥ 0."""
    x_low, x_high, y_low, y_high = window
    a_z, b_z = a[2], b[:, 2]
    for alpha, beta in (
        (a_z - NEAR_M, b_z),
        (a[0] - x_low * a_z, b[:, 0] - x_low * b_z),
        (x_high * a_z - a[0], x_high * b_z - b[:, 0]),
        (a[1] - y_low * a_z, b[:, 1] - y_low * b_z),
        (y_high * a_z - a[1], y_high * b_z - b[:, 1]),
    ):
        with np.errstate(divide="ignore", invalid="ignore"):
            root = -alpha / beta
        near = np.where(beta > 0, np.maximum(near, root), near)
        far = np.where(beta < 0, np.minimum(far, root), far)
        far = np.where((beta == 0) & (alpha < 0), -np.inf, far)
    return near, far


def _walk(
    lines: list[tuple[np.ndarray, np.ndarray]],
    silhouettes: Sequence[np.ndarray],
    t: np.ndarray,
    probe: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of each ray from t: whether it is inside every view's cone just past t, at
    t · (1 + ``probe``), and else the t before which it cannot be: the latest, over the views
    where it is outside, of the next pixel boundary that its image crosses there (+∞ where it
    never crosses one)."""
    past = t * (1 + probe)
    inside = np.ones(t.shape, bool)
    ahead = past.copy()
    for (a, b), mask in zip(lines, silhouettes, strict=True):
        hit, column, row = in_cone(
            (a[0] + past * b[:, 0], a[1] + past * b[:, 1], a[2] + past * b[:, 2]), mask
        )
        inside &= hit
        crossing = np.full(t.shape, np.inf)
        for e, pixel in ((0, column), (1, row)):
            speed = a[2] * b[:, e] - b[:, 2] * a[e]  # the image's du/dt times z²
            edge = pixel + 0.5 * np.sign(speed)
            with np.errstate(divide="ignore", invalid="ignore"):
                at = (edge * a[2] - a[e]) / (b[:, e] - edge * b[:, 2])
            crossing = np.where(
                (speed != 0) & (at > t * (1 - REFERENCE_BEHIND)), np.minimum(crossing, at), crossing
            )
        ahead = np.where(hit, ahead, np.maximum(ahead, crossing))
    return inside, ahead
