"""Where the fake rig's cameras stand and what rays they cast: placement on a ring, OpenCV poses
looking at a point (world up is each camera's −Y), a calibration error applied to a rig, and the
rays of a lens with OpenCV's distortion (:mod:`~.fake_rig`)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.rig import Pose, Rig, RigCamera

__all__ = ["lens_rays", "looking_at", "miscalibrated", "on_ring", "world_rays"]

UNDISTORT_TOLERANCE_PX = 0.01
"""How far ``cv2.projectPoints`` may put an undistorted pixel centre from where it started."""
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)


def on_ring(azimuth_deg: float, radius_m: float, height_m: float) -> np.ndarray:
    azimuth = np.radians(azimuth_deg)
    return np.array([radius_m * np.sin(azimuth), height_m, radius_m * np.cos(azimuth)])


def looking_at(centre_m: np.ndarray, target_m: np.ndarray) -> Pose:
    """The OpenCV pose of a camera at ``centre_m`` looking at ``target_m``, world up its −Y."""
    forward = (target_m - centre_m) / np.linalg.norm(target_m - centre_m)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(forward, right), forward])
    return Pose.checked(rotation, -rotation @ centre_m, "a fake rig camera")


def miscalibrated(rig: Rig, error_deg: float, error_mm: float, rng: np.random.Generator) -> Rig:
    """``rig`` with each camera turned by ``error_deg`` about a random axis and its centre moved
    by ``error_mm`` in a random direction (the virtual camera is exact: it is no device)."""
    if error_deg == 0 and error_mm == 0:
        return rig
    cameras = []
    for camera in rig.cameras:
        axis, shift = rng.standard_normal(3), rng.standard_normal(3)
        turn, _ = cv2.Rodrigues(axis / np.linalg.norm(axis) * np.radians(error_deg))
        rotation = turn @ camera.pose.rotation
        centre = camera.pose.centre_m + shift / np.linalg.norm(shift) * error_mm / 1000.0
        pose = Pose.checked(rotation, -rotation @ centre, camera.name)
        cameras.append(dataclasses.replace(camera, pose=pose))
    return dataclasses.replace(rig, cameras=tuple(cameras))


def lens_rays(camera: RigCamera) -> np.ndarray:
    """The camera-frame ray (x, y, 1) of each pixel centre (H, W, 3): the pixel undistorted by
    ``cv2.undistortPoints``, refused where ``cv2.projectPoints`` does not bring it back."""
    k = camera.intrinsics
    xs, ys = k.pixel_centres()
    pixels = np.stack([xs, ys], -1).reshape(-1, 1, 2)
    coefficients = np.asarray(camera.distortion) if camera.distortion else None
    ideal = cv2.undistortPoints(pixels, camera.matrix, coefficients, criteria=UNDISTORT_CRITERIA)[:, 0]
    local = np.concatenate([ideal, np.ones((ideal.shape[0], 1))], axis=1)
    back, _ = cv2.projectPoints(local, np.zeros(3), np.zeros(3), camera.matrix, coefficients)
    miss_px = float(np.abs(back[:, 0] - pixels[:, 0]).max())
    if not miss_px <= UNDISTORT_TOLERANCE_PX:
        raise StationError(
            f"distortion={camera.distortion} cannot be undone across the {k.width}×{k.height} image "
            f"(a pixel comes back {miss_px:.2g} px away); use milder coefficients"
        )
    return local.reshape(k.height, k.width, 3)


def world_rays(camera: RigCamera, lens_rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The camera's centre and its unit world rays (H, W, 3), from its :func:`lens_rays`."""
    world = lens_rays @ camera.pose.rotation  # Rᵀ · d for each ray
    return camera.pose.centre_m, world / np.linalg.norm(world, axis=-1, keepdims=True)
