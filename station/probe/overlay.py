"""Draw a fitted ball outline on its photo, so that a person can check the fit at a glance.

The outline is drawn as the fitted ellipse (green when the fit is confident, red when it is
not) with a cross at its centre; the edge points it was fitted from are marked in yellow.
HDR radiance is shown scaled so its 99th percentile is white, with a 1/2.2 gamma; integer
codes are shown as they are (scaled to 8 bits).
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.imageio import write_image
from station.probe.ballfit import BallOutline

__all__ = ["draw_outline", "write_overlay"]

SUBPIXEL_BITS = 4
"""cv2 drawing takes fixed-point coordinates; 4 bits place the outline to 1/16 pixel."""


def draw_outline(image: np.ndarray, outline: BallOutline) -> np.ndarray:
    """An 8-bit RGB copy of ``image`` (grey or RGB, integer codes or HDR float) with the outline on it."""
    canvas = _display(image)
    scale = 1 << SUBPIXEL_BITS
    thickness = max(1, round(max(canvas.shape[:2]) / 800))
    colour = (0, 220, 0) if outline.confident else (230, 0, 0)
    for x, y in np.rint(outline.edge_px * scale).astype(np.int64)[:: max(1, len(outline.edge_px) // 360)]:
        cv2.circle(canvas, (int(x), int(y)), thickness * scale, (255, 220, 0), -1, cv2.LINE_AA, SUBPIXEL_BITS)
    (cx, cy), (a, b) = outline.centre_px, outline.axes_px
    centre = (round(cx * scale), round(cy * scale))
    axes = (round(a * scale), round(b * scale))
    cv2.ellipse(
        canvas, centre, axes, outline.angle_deg, 0, 360, colour, thickness, cv2.LINE_AA, SUBPIXEL_BITS
    )
    arm = round(0.03 * min(a, b) * scale)
    for dx, dy in ((arm, 0), (0, arm)):
        start, end = (centre[0] - dx, centre[1] - dy), (centre[0] + dx, centre[1] + dy)
        cv2.line(canvas, start, end, colour, thickness, cv2.LINE_AA, SUBPIXEL_BITS)
    return canvas


def write_overlay(path: str | os.PathLike, image: np.ndarray, outline: BallOutline) -> None:
    """Write :func:`draw_outline` of the image to ``path`` (PNG or JPEG, by its suffix)."""
    write_image(path, draw_outline(image, outline))


def _display(image: np.ndarray) -> np.ndarray:
    values = np.asarray(image)
    if values.ndim == 2:
        values = values[..., None]
    if values.ndim != 3 or values.shape[2] not in (1, 3, 4):
        raise StationError(f"an overlay needs a grey or RGB image, not one of shape {values.shape}")
    values = values[..., :3]
    if values.shape[2] == 1:
        values = np.repeat(values, 3, axis=2)
    if np.issubdtype(values.dtype, np.integer):
        # 8-bit is 0-255 however dark the photo; wider codes (10, 12, 16 bits in a uint16) by their reach
        top = 255 if values.dtype == np.uint8 else (1 << max(int(values.max()), 1).bit_length()) - 1
        return (values.astype(np.float32) * (255.0 / top) + 0.5).astype(np.uint8)
    finite = np.where(np.isfinite(values), values, 0.0).astype(np.float32)
    white = max(float(np.percentile(finite, 99)), 1e-12)
    return (np.clip(finite / white, 0.0, 1.0) ** (1 / 2.2) * 255 + 0.5).astype(np.uint8)
