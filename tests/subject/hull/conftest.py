"""An analytic scene for the hull's tests: a sphere seen by a ring of cameras, its silhouettes
rendered exactly (a pixel is on the silhouette when the ray through its centre meets the
sphere) and its true z-depth in the virtual camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.frames import Intrinsics
from station.core.rig import Rig, RigCamera
from station.drivers.fake_rig_geometry import looking_at as look_at

RADIUS_M = 0.3
RING_M = 2.5
BOX_M = 0.4
"""The volume's half size: the sphere fits, the corners of the virtual image miss it."""


@dataclass(frozen=True)
class SphereScene:
    rig: Rig
    silhouettes: list[np.ndarray]
    depth_m: np.ndarray
    """The sphere's true z-depth in the virtual camera, NaN off it."""
    centre_m: np.ndarray


def sphere_hits(camera: RigCamera, centre_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Distance along each pixel's unit ray to the sphere's near side (H, W), NaN where it misses."""
    origin, rays = camera.rays_world()
    to_centre = centre_m - origin
    along = rays @ to_centre
    gap = along**2 - (to_centre @ to_centre - radius_m**2)
    with np.errstate(invalid="ignore"):
        return np.where(gap >= 0, along - np.sqrt(gap), np.nan)


def sphere_depth(camera: RigCamera, centre_m: np.ndarray, radius_m: float) -> np.ndarray:
    """The sphere's z-depth (H, W) in ``camera``, NaN where the pixel's ray misses it."""
    _, rays = camera.rays_world()
    return sphere_hits(camera, centre_m, radius_m) * (rays @ camera.pose.rotation[2])


def sphere_scene(
    views: int,
    *,
    size: tuple[int, int] = (160, 120),
    virtual_px: int | tuple[int, int] = 128,
    focal_px: float = 150.0,
    virtual_focal_px: float = 280.0,
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    box_m: float = BOX_M,
) -> SphereScene:
    """``views`` cameras of ``size`` on a ring of ``RING_M`` around the origin at its height, a
    virtual camera of ``virtual_px`` (a side, or width and height) between two of them and a
    little above, and a sphere of ``RADIUS_M`` at ``centre_m``; the volume is the cube of half
    size ``box_m`` at the origin."""
    width, height = size
    centre = np.asarray(centre_m, float)
    lens = Intrinsics(focal_px, focal_px, (width - 1) / 2, (height - 1) / 2, width, height)
    cameras = []
    for k in range(views):
        angle = 2 * np.pi * k / views
        position = RING_M * np.array([np.sin(angle), 0.0, -np.cos(angle)])
        cameras.append(RigCamera(f"cam{k:02d}", lens, look_at(position, np.zeros(3))))
    angle = 2 * np.pi * 0.37 / views
    position = RING_M * np.array([np.sin(angle), 0.2, -np.cos(angle)])
    virtual_width, virtual_height = (virtual_px, virtual_px) if isinstance(virtual_px, int) else virtual_px
    virtual = RigCamera(
        "virtual",
        Intrinsics(
            virtual_focal_px,
            virtual_focal_px,
            (virtual_width - 1) / 2,
            (virtual_height - 1) / 2,
            virtual_width,
            virtual_height,
        ),
        look_at(position, np.zeros(3)),
    )
    rig = Rig(tuple(cameras), virtual, np.full(3, -box_m), np.full(3, box_m))
    silhouettes = [np.isfinite(sphere_depth(camera, centre, RADIUS_M)) for camera in cameras]
    return SphereScene(rig, silhouettes, sphere_depth(virtual, centre, RADIUS_M), centre)
