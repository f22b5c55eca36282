"""One subject frame from files: a depth image, an optional texture and an optional mask, for the
single commands (``station normals``, ``station relight --depth``) that work on files rather
than a source.

What a depth file means is checked, not guessed: a colour (or 8-bit) image is not depth, and an
integer image has no unit of its own, so it needs the metres per unit (``--depth-scale``); a
float image (EXR) is metres unless told, and is refused if its values cannot be metres.
"""

from __future__ import annotations

import numpy as np

from station.core.colour import srgb_to_linear
from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.core.imageio import read_image

__all__ = ["MAX_DEPTH_M", "read_depth_frame"]

MAX_DEPTH_M = 20.0
"""The farthest plausible depth reading, in metres: depth cameras read up to about 10 m."""


def read_depth_frame(
    path: str,
    scale: float | None,
    lens: tuple[float, float, float, float],
    texture: str | None = None,
    mask: str | None = None,
    scale_option: str = "--depth-scale",
) -> SubjectFrame:
    """A SubjectFrame from a depth image (× ``scale`` metres, or metres for float data where
    ``scale`` is None; 0, negative, NaN, inf: none) seen through ``lens`` (fx, fy, cx, cy), an
    optional texture (float: linear; 8/16-bit: sRGB, linearised; white without one) and an
    optional mask image (above half its range = subject; depth elsewhere is dropped)."""
    stored = read_image(path)
    depth = _depth_metres(path, stored, scale, scale_option)
    height, width = depth.shape
    if mask is not None:
        depth = np.where(_subject_mask(mask, (height, width)), depth, np.nan)
    albedo = np.ones((height, width, 3), np.float32)
    if texture is not None:
        pixels = read_image(texture)
        if pixels.shape[:2] != (height, width) or pixels.shape[2] < 3:
            raise StationError(f"texture {texture} is not an RGB image of the depth's {width}×{height}")
        albedo = pixels[..., :3].astype(np.float32)
        if np.issubdtype(pixels.dtype, np.integer):
            albedo = srgb_to_linear(albedo / np.iinfo(pixels.dtype).max).astype(np.float32)
    return SubjectFrame(depth, albedo, Intrinsics(*lens, width, height), 0.0, 0, "file")


def _depth_metres(path: str, stored: np.ndarray, scale: float | None, option: str) -> np.ndarray:
    """The stored depth in metres (NaN = none), refusing what cannot be a depth map."""
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise StationError(f"a depth scale of {scale} m per unit must be positive")
    channels = stored.shape[2]
    if channels > 2 and not all(np.array_equal(stored[..., 0], stored[..., c]) for c in (1, 2)):
        raise StationError(
            f"{path} is a colour image ({channels} channels that differ), not depth: give a one-channel "
            f"depth image (an EXR in metres, or a 16-bit PNG with {option})"
        )
    if stored.dtype == np.uint8:
        raise StationError(
            f"{path} is an 8-bit image, not depth: give an EXR in metres or a 16-bit PNG with {option}"
        )
    values = stored[..., 0].astype(np.float64)
    finite = values[np.isfinite(values) & (values > 0)]
    largest = float(finite.max()) if finite.size else 0.0
    if scale is None and np.issubdtype(stored.dtype, np.integer):
        hint = " (millimetres by the look of them: 0.001)" if largest > MAX_DEPTH_M else ""
        raise StationError(
            f"{path} stores integer depth (up to {largest:g}) with no unit: give {option}, the "
            f"metres per stored unit{hint}"
        )
    depth = values * (1.0 if scale is None else scale)
    if scale is None and largest > MAX_DEPTH_M:
        raise StationError(
            f"{path} holds depth up to {largest:g}, too far for metres (over {MAX_DEPTH_M:g} m): give "
            f"{option}, the metres per stored unit (0.001 for millimetres)"
        )
    return np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)


def _subject_mask(path: str, shape: tuple[int, int]) -> np.ndarray:
    """True where a mask image marks the subject: above half its range (so a JPEG's ringing
    around black and white does not count), in its first channel."""
    pixels = read_image(path)
    if pixels.shape[:2] != shape:
        raise StationError(
            f"mask {path} is {pixels.shape[1]}×{pixels.shape[0]}, not the depth's {shape[1]}×{shape[0]}"
        )
    first = pixels[..., 0]
    half = np.iinfo(first.dtype).max / 2 if np.issubdtype(first.dtype, np.integer) else 0.5
    return first > half
