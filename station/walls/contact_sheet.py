"""One PNG that shows a run at a glance: probe, environment with lights, normals, relit frame."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from station.core.imageio import write_image
from station.core.lightset import LightSet
from station.core.products import Lighting, NormalMap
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


def contact_sheet(lighting: Lighting, normals: NormalMap, relit_srgb8: np.ndarray) -> np.ndarray:
    """The four tiles side by side, 8-bit sRGB: a lighting, and a frame's normals and relit
    picture. A Site B has no probe (it stays at Site A): its tile says so."""
    if lighting.hdr is None:
        probe, probe_label = np.zeros((TILE_HEIGHT, TILE_HEIGHT, 3), np.uint8), "probe: at Site A"
    else:
        hdr = lighting.hdr.radiance
        probe, probe_label = tonemap_srgb8(hdr, auto_exposure(hdr)), "probe (HDR)"
    env8 = environment_with_lights(lighting.env.radiance, lighting.lights)
    shown = np.where(normals.valid[..., None], normals.normals * 0.5 + 0.5, 0.0)
    normals8 = np.rint(np.clip(shown, 0, 1) * 255).astype(np.uint8)
    tiles = [
        _tile(probe, probe_label),
        _tile(env8, f"environment, {_light_count(lighting.lights)}"),
        _tile(normals8, "normals"),
        _tile(relit_srgb8, "relit"),
    ]
    return np.hstack(tiles)


def write_contact_sheet(
    path: str | Path, lighting: Lighting, normals: NormalMap, relit_srgb8: np.ndarray
) -> None:
    write_image(path, contact_sheet(lighting, normals, relit_srgb8))


def _light_count(lights: LightSet) -> str:
    """How many lights, and why fewer than were sampled where culling dropped some."""
    dropped = lights.sampled_count - lights.count
    culled = f" ({lights.sampled_count} sampled, {dropped} culled for the material)" if dropped else ""
    return f"{lights.count} lights{culled}"
