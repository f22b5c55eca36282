"""One PNG that shows a run at a glance: probe, environment with lights, normals, relit frame."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from station.core.imageio import write_image
from station.loop.live import LastFrame
from station.subject.tonemap import auto_exposure, tonemap_srgb8
from station.walls.probe_view import environment_with_lights

__all__ = ["contact_sheet", "write_contact_sheet"]

TILE_HEIGHT = 256


def _tile(image: np.ndarray, label: str) -> np.ndarray:
    h, w = image.shape[:2]
    tile = cv2.resize(image, (max(1, round(w * TILE_HEIGHT / h)), TILE_HEIGHT), interpolation=cv2.INTER_AREA)
    banner = np.zeros((24, tile.shape[1], 3), np.uint8)
    cv2.putText(banner, label, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([banner, tile])


def contact_sheet(last: LastFrame) -> np.ndarray:
    """The four tiles side by side, 8-bit sRGB."""
    hdr = last.lighting.hdr.radiance
    probe = tonemap_srgb8(hdr, auto_exposure(hdr))
    env8 = environment_with_lights(last.lighting.env.radiance, last.lighting.lights)
    normals = np.where(last.normals.valid[..., None], last.normals.normals * 0.5 + 0.5, 0.0)
    normals8 = np.rint(np.clip(normals, 0, 1) * 255).astype(np.uint8)
    tiles = [
        _tile(probe, "probe (HDR)"),
        _tile(env8, f"environment, {last.lighting.lights.count} lights"),
        _tile(normals8, "normals"),
        _tile(last.srgb8, "relit"),
    ]
    return np.hstack(tiles)


def write_contact_sheet(path: str | Path, last: LastFrame) -> None:
    write_image(path, contact_sheet(last))
