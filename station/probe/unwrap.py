"""Unwrap a mirror-ball HDR image into a lat-long environment map, exactly.

The remap is computed once per calibration with the finite-distance ray–sphere
model of :mod:`station.core.mirrorball`; each frame is then a single ``cv2.remap`` onto a
``supersample``× finer grid and a solid-angle-weighted average back to the map's
texels. One tap per texel undersamples the ball's centre when the ball's image is
large against the map (several pixels per texel): a 360-pixel ball unwrapped to 360×180
with one tap per texel was 1.4–2.3% off in irradiance, as a pixel-wide sun was caught or
missed; 2×2 taps 0.11–0.29%, 3×3 0.03–0.28%, at 0.3, 1.1–2.0 and 2.7–4.1 ms here
(``station bench unwrap``). By default k = ⌈ball diameter in pixels / map height⌉, capped at 4
(and at :data:`MAX_GRID_WIDTH` / map width).
Texels in the blind cone behind the ball (half-angle asin(R/d)) or whose ball
point falls outside the image are invalid; they are filled with the mean radiance
of the valid texels bordering them, so the map stays finite and energy stays
close to the visible surround, and the mask says which texels were filled.

The tables (:func:`unwrap_tables`) depend only on the geometry, the lens and the map's size,
so they are cached on disk beside the OpenCL platform ranking (:mod:`station.core.cache`): ~1 s of
start-up the first time, a few milliseconds after.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from station.core.cache import cached_arrays
from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry, ball_points_for_directions
from station.core.products import EnvironmentMap, HdrImage

__all__ = ["MAX_GRID_WIDTH", "TABLES_VERSION", "EnvmapSettings", "UnwrapStage", "unwrap_tables"]

MAX_GRID_WIDTH = 4096
"""The widest grid the unwrap tables are computed for, in texels: the map's width times the
supersampling. 4096×2048 took 47 s and 1.5 GB here the first time (2048×1024 10 s and 0.5 GB;
cached after), so a map of ``--width 1000000`` is refused rather than run out of memory."""


@dataclass(frozen=True)
class EnvmapSettings:
    """``[envmap]``: the environment map's size and the unwrap's supersampling."""

    width: int = 360
    """Map width in texels, twice the height (360° of longitude); at most :data:`MAX_GRID_WIDTH`."""
    height: int = 180
    """Map height in texels, at least 4; 180 is one texel per degree of latitude."""
    supersample: int | None = None
    """Taps per texel side, 1 to 8 and at most :data:`MAX_GRID_WIDTH` / width; unset picks
    ⌈ball diameter / map height⌉ up to 4 (1 is fastest)."""

    def __post_init__(self) -> None:
        if self.width != 2 * self.height or self.height < 4:
            raise StationError(
                f"an environment map of {self.width}×{self.height} must be 2:1 and at least 8×4"
            )
        if self.width > MAX_GRID_WIDTH:
            raise StationError(
                f"an environment map {self.width} texels wide is wider than the {MAX_GRID_WIDTH} allowed"
            )
        if self.supersample is not None and not 1 <= self.supersample <= 8:
            raise StationError(f"unwrap supersampling {self.supersample} must be between 1 and 8")
        if self.supersample is not None and self.supersample * self.width > MAX_GRID_WIDTH:
            raise StationError(
                f"unwrap supersampling {self.supersample} of a {self.width}-texel-wide map makes a grid "
                f"wider than the {MAX_GRID_WIDTH} allowed"
            )


class UnwrapStage:
    """HdrImage → :class:`EnvironmentMap` for one ball geometry and image size."""

    name = "unwrap"

    def __init__(
        self, ball: BallGeometry, intrinsics: Intrinsics, settings: EnvmapSettings | None = None
    ) -> None:
        settings = settings or EnvmapSettings()
        width, height, supersample = settings.width, settings.height, settings.supersample
        if supersample is None:
            diameter_px = 2.0 * intrinsics.fx * np.tan(ball.blind_cone_half_angle_rad)
            supersample = int(np.clip(np.ceil(diameter_px / height), 1, min(4, MAX_GRID_WIDTH // width)))
        self.intrinsics = intrinsics
        self.k = k = supersample
        # Sub-texel directions: the k×k grid of a (k·W)×(k·H) map nests inside each texel.
        tables = unwrap_tables(ball, intrinsics, k * width, k * height)
        self.map_x, self.map_y, sub_valid = tables["map_x"], tables["map_y"], tables["valid"]
        # Each sub-sample counts by its solid angle; invalid ones not at all.
        sub_weight = (latlong_solid_angles(k * width, k * height) * sub_valid).astype(np.float32)
        self.sub_weight = np.ascontiguousarray(np.repeat(sub_weight[..., None], 3, axis=2))
        mean_weight = _block_mean(sub_weight, width, height)
        self.valid = _block_mean(sub_valid.astype(np.float32), width, height) >= 0.5
        inverse = np.where(mean_weight > 0, 1.0 / np.maximum(mean_weight, 1e-30), 0.0).astype(np.float32)
        self.inverse_weight = np.ascontiguousarray(np.repeat(inverse[..., None], 3, axis=2))
        self.solid_angle_sr = latlong_solid_angles(width, height)
        ring = (
            cv2.dilate(self.valid.astype(np.uint8) ^ 1, np.ones((3, 3), np.uint8)).astype(bool) & self.valid
        )
        self.border = np.flatnonzero(ring)
        fine_shape = (k * height, k * width, 3)
        self._scratch = (
            np.empty(fine_shape, np.float32),
            np.empty(fine_shape, np.float32),
            np.empty((height, width, 3), np.float32),
        )
        self.invalid = np.flatnonzero(~self.valid)

    def __call__(self, hdr: HdrImage) -> EnvironmentMap:
        if hdr.radiance.shape[:2] != (self.intrinsics.height, self.intrinsics.width):
            raise StationError(
                f"the probe image is {hdr.radiance.shape[1]}×{hdr.radiance.shape[0]} but the calibration "
                f"is for {self.intrinsics.width}×{self.intrinsics.height}"
            )
        if self.k == 1:
            env = cv2.remap(
                hdr.radiance, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        else:
            # The k²-times larger intermediates are kept between frames: allocated afresh they
            # cost more than the arithmetic (page faults; 1.2 against 0.6 ms here at k = 2).
            w = self._scratch
            cv2.remap(
                hdr.radiance,
                self.map_x,
                self.map_y,
                cv2.INTER_LINEAR,
                dst=w[0],
                borderMode=cv2.BORDER_REPLICATE,
            )
            cv2.multiply(w[0], self.sub_weight, dst=w[1])
            height, width = self.valid.shape
            cv2.resize(w[1], (width, height), dst=w[2], interpolation=cv2.INTER_AREA)
            env = cv2.multiply(w[2], self.inverse_weight)
        if len(self.invalid):
            flat = env.reshape(-1, 3)
            flat[self.invalid] = flat[self.border].mean(axis=0) if len(self.border) else 0.0
        return EnvironmentMap(
            radiance=env, valid=self.valid, solid_angle_sr=self.solid_angle_sr, sequence=hdr.sequence
        )


TABLES_VERSION = 1
"""The unwrap tables' cache format; bump it whenever :func:`unwrap_tables` computes differently."""


def unwrap_tables(
    ball: BallGeometry, intrinsics: Intrinsics, width: int, height: int
) -> dict[str, np.ndarray]:
    """Where each texel of a ``width``×``height`` lat-long map sees the ball in the image:
    ``map_x`` and ``map_y`` (float32, cv2.remap's maps) and ``valid`` (outside the blind cone,
    inside the image).

    They depend only on these inputs, so they are kept on disk (:mod:`station.core.cache`):
    the bisection costs ~1 s at 720×360 here, a cached entry a few milliseconds.
    """
    key = {
        "version": TABLES_VERSION,
        "ball": ball.to_dict(),
        "intrinsics": intrinsics.to_dict(),
        "map": [width, height],
        "dtype": "float32",
    }
    return cached_arrays("unwrap", key, lambda: _compute_tables(ball, intrinsics, width, height))


def _compute_tables(
    ball: BallGeometry, intrinsics: Intrinsics, width: int, height: int
) -> dict[str, np.ndarray]:
    points, visible = ball_points_for_directions(latlong_directions(width, height), ball)
    pixels = intrinsics.project(points)
    # Pixel centres sit at integers (OpenCV's convention), so the image spans −0.5 to size − 0.5
    # and the projected points are cv2.remap's maps as they are.
    inside = (
        (pixels[..., 0] >= -0.5)
        & (pixels[..., 0] <= intrinsics.width - 0.5)
        & (pixels[..., 1] >= -0.5)
        & (pixels[..., 1] <= intrinsics.height - 0.5)
    )
    return {
        "map_x": pixels[..., 0].astype(np.float32),
        "map_y": pixels[..., 1].astype(np.float32),
        "valid": visible & inside,
    }


def _block_mean(values: np.ndarray, width: int, height: int) -> np.ndarray:
    """Means over the k×k blocks of a k-times finer image (OpenCV's area resampling)."""
    return cv2.resize(values, (width, height), interpolation=cv2.INTER_AREA)
