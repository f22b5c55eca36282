"""Pictures of the lighting for people: the environment map with its lights drawn on it,
and the environment as faces for Site B's surround projectors.

Faces are pinhole views of the lat-long map from the probe's centre, each along a wall
direction: by default the six cube faces (90° each, the world frame of
:mod:`station.core.envmap`: +y up, −z ahead), or a site's own walls given as
``name:yaw,pitch,fov`` in degrees. They share one exposure, so the walls match. Each wall's
``name`` names its file (``faces:``) and its picture on the web wall, and its ``label`` says
in words where it looks.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from station.core.envmap import directions_to_latlong
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.subject.tonemap import auto_exposure, tonemap_srgb8

__all__ = [
    "CUBE_FACES",
    "WallDirection",
    "environment_faces",
    "environment_with_lights",
    "parse_wall_directions",
]


@dataclass(frozen=True)
class WallDirection:
    """A surround wall seen from the probe: yaw (about +y, 0 = −z, 90 = +x), pitch (up), fov."""

    name: str
    yaw_deg: float
    pitch_deg: float
    fov_deg: float = 90.0

    def rays(self, size: int) -> np.ndarray:
        """Unit world directions (size, size, 3) through the wall's pixel centres."""
        half = np.tan(np.radians(self.fov_deg) / 2.0)
        s = (np.arange(size) + 0.5) / size * 2.0 - 1.0
        x, y = np.meshgrid(s * half, -s * half)
        local = np.stack([x, y, -np.ones_like(x)], axis=-1)  # camera looking along −z, +y up
        yaw, pitch = np.radians(self.yaw_deg), np.radians(self.pitch_deg)
        tilt = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
        turn = np.array([[np.cos(yaw), 0, -np.sin(yaw)], [0, 1, 0], [np.sin(yaw), 0, np.cos(yaw)]])
        world = local @ (turn @ tilt).T
        return world / np.linalg.norm(world, axis=-1, keepdims=True)

    @property
    def label(self) -> str:
        """Where the wall looks, for a person: ``Front (−Z: where the Site A camera looks)`` for
        a wall along an axis, ``Stage (yaw 30°, pitch 10°, 60° wide)`` otherwise."""
        centre = self.rays(1)[0, 0]
        axis = tuple(int(v) for v in np.rint(centre)) if np.abs(centre).max() > 1 - 1e-9 else ()
        where = AXIS_WORDS.get(axis) or f"yaw {self.yaw_deg:g}°, pitch {self.pitch_deg:g}°"
        wide = "" if self.fov_deg == 90 else f", {self.fov_deg:g}° wide"
        return f"{self.name[:1].upper()}{self.name[1:]} ({where}{wide})"


AXIS_WORDS: dict[tuple[int, ...], str] = {
    (0, 0, -1): "−Z: where the Site A camera looks",
    (0, 0, 1): "+Z: behind the Site A camera",
    (1, 0, 0): "+X: to the camera's right",
    (-1, 0, 0): "−X: to the camera's left",
    (0, 1, 0): "+Y: overhead",
    (0, -1, 0): "−Y: the floor",
}
"""The world axes (:mod:`station.core.envmap`) in words."""


CUBE_FACES = (
    WallDirection("front", 0, 0),
    WallDirection("right", 90, 0),
    WallDirection("back", 180, 0),
    WallDirection("left", -90, 0),
    WallDirection("up", 0, 90),
    WallDirection("down", 0, -90),
)


def parse_wall_directions(text: str) -> tuple[WallDirection, ...]:
    """``front:0,0,90;left:-90,0,90`` → wall directions (``yaw,pitch[,fov]`` in degrees)."""
    walls = []
    for item in filter(None, (part.strip() for part in text.split(";"))):
        name, sep, numbers = item.partition(":")
        try:
            values = [float(v) for v in numbers.split(",")] if sep else []
        except ValueError:
            values = []
        if not name or len(values) not in (2, 3) or not all(np.isfinite(values)):
            raise StationError(f"wall direction {item!r} is not name:yaw,pitch[,fov] in degrees")
        if len(values) == 3 and not 0 < values[2] < 180:
            raise StationError(f"wall {name!r}: a field of view of {values[2]}° must lie in (0, 180)")
        walls.append(WallDirection(name, *values))
    if not walls:
        raise StationError(f"{text!r} names no wall directions")
    return tuple(walls)


def environment_faces(
    radiance: np.ndarray, walls: tuple[WallDirection, ...] = CUBE_FACES, size: int = 256
) -> dict[str, np.ndarray]:
    """8-bit sRGB faces (size, size, 3) of a lat-long map, one per wall, at one shared exposure."""
    height, width = radiance.shape[:2]
    faces = {}
    for wall in walls:
        xy = directions_to_latlong(wall.rays(size), width, height).astype(np.float32)
        xy[..., 0] %= width
        faces[wall.name] = cv2.remap(
            radiance,
            xy[..., 0],
            np.clip(xy[..., 1], 0, height - 1),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
    exposure = auto_exposure(np.concatenate([f.reshape(-1, 3) for f in faces.values()]))
    return {name: tonemap_srgb8(face, exposure) for name, face in faces.items()}


def environment_with_lights(radiance: np.ndarray, lights: LightSet) -> np.ndarray:
    """The lat-long map tone-mapped to 8-bit sRGB with a red dot at each light."""
    image = tonemap_srgb8(radiance, auto_exposure(radiance))
    height, width = image.shape[:2]
    for x, y in directions_to_latlong(lights.directions, width, height):
        cv2.circle(image, (round(x), round(y)), 1, (255, 40, 40), -1, cv2.LINE_AA)
    return image
