"""Unwrap a mirror-ball HDR image into a lat-long environment map, exactly.

The remap is computed once per calibration with the finite-distance ray–sphere
model of :mod:`station.mirrorball`; each frame is then a single ``cv2.remap``.
Texels in the blind cone behind the ball (half-angle asin(R/d)) or whose ball
point falls outside the image are invalid; they are filled with the mean radiance
of the valid texels bordering them, so the map stays finite and energy stays
close to the visible surround, and the mask says which texels were filled.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from station.envmap import latlong_directions, latlong_solid_angles
from station.errors import StationError
from station.frames import Intrinsics
from station.mirrorball import BallGeometry, ball_points_for_directions
from station.stages.merge import HdrImage

__all__ = ["EnvironmentMap", "UnwrapStage"]


@dataclass(frozen=True)
class EnvironmentMap:
    """Lat-long radiance (H, 2H, 3) float32 in the convention of :mod:`station.envmap`."""

    radiance: np.ndarray
    valid: np.ndarray
    solid_angle_sr: np.ndarray
    sequence: int


class UnwrapStage:
    """HdrImage → :class:`EnvironmentMap` for one ball geometry and image size."""

    name = "unwrap"

    def __init__(
        self, ball: BallGeometry, intrinsics: Intrinsics, width: int = 360, height: int = 180
    ) -> None:
        if width != 2 * height or height < 4:
            raise StationError(f"an environment map of {width}×{height} must be 2:1 and at least 8×4")
        self.intrinsics = intrinsics
        points, visible = ball_points_for_directions(latlong_directions(width, height), ball)
        pixels = intrinsics.project(points)
        inside = (
            (pixels[..., 0] >= 0)
            & (pixels[..., 0] <= intrinsics.width)
            & (pixels[..., 1] >= 0)
            & (pixels[..., 1] <= intrinsics.height)
        )
        self.valid = visible & inside
        # OpenCV addresses pixel centres at integers; ours sit at +0.5.
        self.map_x = (pixels[..., 0] - 0.5).astype(np.float32)
        self.map_y = (pixels[..., 1] - 0.5).astype(np.float32)
        self.solid_angle_sr = latlong_solid_angles(width, height)
        ring = (
            cv2.dilate(self.valid.astype(np.uint8) ^ 1, np.ones((3, 3), np.uint8)).astype(bool) & self.valid
        )
        self.border = ring

    def __call__(self, hdr: HdrImage) -> EnvironmentMap:
        if hdr.radiance.shape[:2] != (self.intrinsics.height, self.intrinsics.width):
            raise StationError(
                f"the probe image is {hdr.radiance.shape[1]}×{hdr.radiance.shape[0]} but the calibration "
                f"is for {self.intrinsics.width}×{self.intrinsics.height}"
            )
        env = cv2.remap(
            hdr.radiance, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        if not self.valid.all():
            fill = env[self.border].mean(axis=0) if self.border.any() else np.zeros(3, np.float32)
            env[~self.valid] = fill
        return EnvironmentMap(
            radiance=env, valid=self.valid, solid_angle_sr=self.solid_angle_sr, sequence=hdr.sequence
        )
