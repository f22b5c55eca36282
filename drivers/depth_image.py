"""One subject frame from files: a depth image and an optional texture, for the single commands
(``station normals``, ``station relight --depth``) that work on files rather than a source."""

from __future__ import annotations

import numpy as np

from station.core.colour import srgb_to_linear
from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.core.imageio import read_image

__all__ = ["read_depth_frame"]


def read_depth_frame(
    path: str, scale: float, lens: tuple[float, float, float, float], texture: str | None = None
) -> SubjectFrame:
    """A SubjectFrame from a depth image (× ``scale`` metres; 0, negative, NaN, inf: none) seen
    through ``lens`` (fx, fy, cx, cy), and an optional texture (float: linear; 8/16-bit: sRGB,
    linearised), white without one."""
    if not (np.isfinite(scale) and scale > 0):
        raise StationError(f"a depth scale of {scale} m per unit must be positive")
    stored = read_image(path)
    depth = stored[..., 0].astype(np.float64) * scale
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    height, width = depth.shape
    albedo = np.ones((height, width, 3), np.float32)
    if texture is not None:
        pixels = read_image(texture)
        if pixels.shape[:2] != (height, width) or pixels.shape[2] < 3:
            raise StationError(f"texture {texture} is not an RGB image of the depth's {width}×{height}")
        albedo = pixels[..., :3].astype(np.float32)
        if np.issubdtype(pixels.dtype, np.integer):
            albedo = srgb_to_linear(albedo / np.iinfo(pixels.dtype).max).astype(np.float32)
    return SubjectFrame(depth, albedo, Intrinsics(*lens, width, height), 0.0, 0, "file")
