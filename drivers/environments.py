"""HDR environments for the fake mirror-ball camera: procedural scenes and lat-long files.

Every map is a float32 lat-long array (H, 2H, 3) in the convention of
:mod:`station.core.envmap`, in relative radiance units (sky ≈ 1).

- ``sky``: a blue-to-white sky over brown ground (darkening to the nadir) with a small sun
  (angular radius 0.27°) ``sun`` times brighter than the zenith sky (default 1e4), the
  stiff case of DESIGN.md, and a neutral grey card ahead of the camera
  (:data:`GREY_CARD_DEG`). The sun stands at :data:`SUN_DIRECTION` unless told otherwise.
- ``panels``: a dim grey room with four coloured emissive panels at known directions.
- ``rainbow``: the paper's demo, hues sweeping once around the azimuth, brighter above.
- ``band:FROM,TO``: a rim-confusing room (:func:`rim_band`): a dim grey room with a dark ring
  FROM–TO degrees around the camera's forward axis. Just beyond the blind cone, the ball
  reflects such a ring as a strong circle a few pixels inside its rim, while the rim itself
  only steps by the ball's reflectance against the same grey (none at reflectance 1).
- ``file:PATH``: any lat-long EXR or HDR image, read through OpenImageIO.

Two lights can be added to any map as layers of their own (the fake's moving scene,
:mod:`~.fake_dynamics`, weights them over time): :func:`sun_disk`, the ``sky``'s sun alone at
any direction, and :func:`lamp`, a warm studio lamp (:data:`LAMP_DIRECTION`, 6° radius) whose
power at the default radiance of 130 is about the whole sky's (4.0 against 4.5 in green),
some six times the sun's. Both spread a disk over the texels it covers
(:func:`disk_radiance`), so the map integrates to the disk's true power at any size.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from station.core.envmap import direction_angles, latlong_directions, latlong_solid_angles, uv_directions
from station.core.errors import StationError
from station.core.imageio import read_radiance

__all__ = [
    "ENVIRONMENTS",
    "GREY_CARD_DEG",
    "GREY_CARD_RADIANCE",
    "LAMP_DIRECTION",
    "LAMP_RADIUS_RAD",
    "LAMP_RGB",
    "PANELS",
    "SUN_DIRECTION",
    "SUN_RADIUS_RAD",
    "SUN_RGB",
    "disk_radiance",
    "lamp",
    "load_environment",
    "panels",
    "rainbow",
    "rim_band",
    "sky",
    "sun_disk",
]

SUN_DIRECTION = np.array([0.35, 0.6, 0.72]) / np.linalg.norm([0.35, 0.6, 0.72])
"""Where the ``sky`` sun stands: up, to the right and behind the probe camera, so the ball shows it."""

SUN_RADIUS_RAD = np.radians(0.27)
SUN_RGB = np.array([1.0, 0.95, 0.85])
"""The sun's colour: its radiance is ``sun`` × this."""

LAMP_DIRECTION = np.array([-0.6, 0.3, 0.74]) / np.linalg.norm([-0.6, 0.3, 0.74])
"""Where the lamp stands: left of and behind the probe camera, 17.5° up (azimuth −141°), well
away from the sun, so the ball shows it and it lights a subject facing the camera from the front."""

LAMP_RADIUS_RAD = np.radians(6.0)
LAMP_RGB = np.array([1.0, 0.9, 0.75])
"""The lamp's warm colour: its radiance is ``lamp_radiance`` × this."""

GREY_CARD_RADIANCE = 0.18
GREY_CARD_DEG = (-12.0, 12.0, -9.0, -1.0)
"""A neutral grey card in the ``sky`` scene, straight ahead of the probe camera and just below
the horizon (azimuth from, to; elevation from, to; degrees): the camera sees it past the
ball in the lower corners of its image, as a card placed for white balance would be."""


def _in_grey_card(dirs: np.ndarray) -> np.ndarray:
    azimuth, elevation = (np.degrees(angle) for angle in direction_angles(dirs))
    a0, a1, e0, e1 = GREY_CARD_DEG
    return (azimuth >= a0) & (azimuth <= a1) & (elevation >= e0) & (elevation <= e1)


def sky(height: int, sun: float = 1e4, sun_direction: np.ndarray = SUN_DIRECTION) -> np.ndarray:
    """Sky gradient over ground, plus a sun disk of radiance ``sun`` × the zenith sky at the
    unit vector ``sun_direction``.

    The disk is smaller than a texel at most sizes, so its power (radiance × its solid
    angle) is spread over the texels it covers in proportion to their coverage: the map
    then integrates to the true sun power at any resolution.
    """
    width = 2 * height
    dirs = latlong_directions(width, height)
    up = dirs[..., 1:2]
    zenith = np.array([0.35, 0.55, 1.0])
    haze = np.array([0.9, 0.95, 1.0])
    ground = np.array([0.18, 0.12, 0.08])
    # Ground darkens towards the nadir (shadow) and carries a gentle pattern: real
    # surroundings span many brightness levels, which calibration needs.
    azimuth = direction_angles(dirs)[0][..., None]
    shade = np.exp(4.0 * np.clip(up, -1.0, 0.0)) * (1.0 + 0.3 * np.sin(5.0 * azimuth))
    env = np.where(up >= 0, haze + (zenith - haze) * np.sqrt(np.clip(up, 0.0, 1.0)), ground * shade)
    env = np.where(_in_grey_card(dirs)[..., None], GREY_CARD_RADIANCE, env)
    env = env + disk_radiance(dirs, sun_direction, SUN_RADIUS_RAD, sun * SUN_RGB)
    return env.astype(np.float32)


def sun_disk(height: int, sun: float, direction: np.ndarray, dirs: np.ndarray | None = None) -> np.ndarray:
    """The ``sky``'s sun alone (radiance ``sun`` × :data:`SUN_RGB`) at the unit vector
    ``direction``, as a float32 map (H, 2H, 3); ``dirs`` may pass ``latlong_directions`` of
    that size, to save computing them."""
    if dirs is None:
        dirs = latlong_directions(2 * height, height)
    return disk_radiance(dirs, direction, SUN_RADIUS_RAD, sun * SUN_RGB).astype(np.float32)


def lamp(height: int, radiance: float) -> np.ndarray:
    """The lamp alone: a disk of :data:`LAMP_RADIUS_RAD` at :data:`LAMP_DIRECTION` with
    radiance ``radiance`` × :data:`LAMP_RGB`, as a float32 map (H, 2H, 3)."""
    dirs = latlong_directions(2 * height, height)
    return disk_radiance(dirs, LAMP_DIRECTION, LAMP_RADIUS_RAD, radiance * LAMP_RGB).astype(np.float32)


def disk_radiance(
    dirs: np.ndarray,
    centre: np.ndarray,
    radius: float,
    radiance_rgb: np.ndarray,
    rows: slice | None = None,
) -> np.ndarray:
    """A disk of ``radiance_rgb`` and angular radius ``radius`` about the unit vector ``centre``
    on the lat-long map whose texel directions are ``dirs`` (H, W, 3): float64 (H, W, 3), its
    power (radiance × the disk's solid angle) spread over the texels in proportion to their
    coverage, so that the map integrates to the true power at any resolution. With ``rows``
    (a slice with a start, holding every texel within ``radius`` + 4π/H of the centre) only
    those rows are computed and returned: what a moving disk needs each frame."""
    height, width = dirs.shape[:2]
    band = slice(0, height) if rows is None else rows
    cover = _disk_coverage(dirs[band], centre, radius, width, height, band.start)
    disk_sr = 2.0 * np.pi * (1.0 - np.cos(radius))
    covered_sr = float((cover * latlong_solid_angles(width, height)[band]).sum())
    return cover[..., None] * radiance_rgb * (disk_sr / covered_sr)


def _disk_coverage(
    dirs: np.ndarray, centre: np.ndarray, radius: float, width: int, height: int, first_row: int = 0
) -> np.ndarray:
    """Fraction of each texel inside a small disk on the sphere, by 8×8 supersampling; a disk
    that every sample misses (far smaller than a texel) covers the texel it lies in. ``dirs``
    may be the rows from ``first_row`` on of a ``width`` × ``height`` map."""
    cosines = dirs @ centre
    near = cosines > np.cos(radius + 4.0 * np.pi / height)
    cover = np.zeros(dirs.shape[:2])
    offsets = (np.arange(8) + 0.5) / 8.0 - 0.5
    rows, columns = np.nonzero(near)
    uu = (columns[:, None, None] + 0.5 + offsets[None, None, :]) / width
    vv = (rows[:, None, None] + first_row + 0.5 + offsets[None, :, None]) / height
    sub = uv_directions(uu, vv)  # (texels, 8, 8, 3): each texel's samples, as np.meshgrid lays them
    cover[rows, columns] = np.mean(sub @ centre >= np.cos(radius), axis=(1, 2))
    if not cover.any():
        cover[np.unravel_index(np.argmax(cosines), cover.shape)] = 1.0
    return cover


PANELS = (
    (np.array([1.0, 0.3, 0.2]), np.array([0.0, 0.2, 1.0]), 40.0),
    (np.array([0.2, 1.0, 0.3]), np.array([1.0, 0.1, 0.0]), 25.0),
    (np.array([0.3, 0.4, 1.0]), np.array([-1.0, 0.3, 0.2]), 30.0),
    (np.array([1.0, 0.9, 0.6]), np.array([0.0, 1.0, 0.0]), 60.0),
)
"""(colour, direction, radiance) of the ``panels`` room's lights; each is a 20°-wide square."""


def panels(height: int) -> np.ndarray:
    """A dim grey room lit by the coloured square panels of :data:`PANELS`."""
    dirs = latlong_directions(2 * height, height)
    env = np.full(dirs.shape, 0.05) * (1.0 + 0.5 * dirs[..., 1:2])
    half = np.radians(10.0)
    for colour, direction, radiance in PANELS:
        axis = direction / np.linalg.norm(direction)
        helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        right = np.cross(helper, axis)
        right /= np.linalg.norm(right)
        up = np.cross(axis, right)
        front = dirs @ axis
        inside = (
            (front > 0)
            & (np.abs(np.arctan2(dirs @ right, front)) < half)
            & (np.abs(np.arctan2(dirs @ up, front)) < half)
        )
        env[inside] = colour * radiance
    return env.astype(np.float32)


def rainbow(height: int) -> np.ndarray:
    """The paper's demo: fully saturated hues once around the azimuth, brighter towards +Y."""
    width = 2 * height
    hue = ((np.arange(width) + 0.5) / width * 360.0).astype(np.float32)
    hsv = np.stack([hue, np.ones_like(hue), np.ones_like(hue)], axis=-1)[None]
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    up = latlong_directions(width, height)[..., 1:2]
    return (rgb * (1.0 + 4.0 * np.clip(up, 0.0, 1.0) ** 2)).astype(np.float32)


def rim_band(height: int, from_deg: float, to_deg: float, contrast: float = 50.0) -> np.ndarray:
    """A grey room (0.3, a little brighter above) with a ring ``contrast`` times darker at
    ``from_deg``–``to_deg`` from −Z, the camera's forward axis: what lies just behind the ball."""
    if not 0 <= from_deg < to_deg <= 180 or not contrast >= 1:
        raise StationError(f"a rim band needs 0 ≤ from < to ≤ 180 degrees, not {from_deg}–{to_deg}")
    dirs = latlong_directions(2 * height, height)
    env = np.full(dirs.shape, 0.3) * (1.0 + 0.3 * dirs[..., 1:2])
    angle = np.degrees(np.arccos(np.clip(-dirs[..., 2], -1.0, 1.0)))
    env[(angle >= from_deg) & (angle <= to_deg)] /= contrast
    return env.astype(np.float32)


ENVIRONMENTS = {"sky": sky, "panels": panels, "rainbow": rainbow}
"""Procedural environments by name; each takes the map height in texels."""


def load_environment(spec: str, height: int = 256, sun: float = 1e4) -> np.ndarray:
    """The environment named by ``spec``: a key of :data:`ENVIRONMENTS` or ``file:PATH``."""
    if spec.startswith("file:"):
        path = Path(spec[len("file:") :])
        env = read_radiance(path, "environment")
        if env.shape[1] != 2 * env.shape[0]:
            raise StationError(f"environment {path} is {env.shape[1]}×{env.shape[0]}, not a 2:1 lat-long map")
        return env
    if spec == "sky":
        return sky(height, sun)
    if spec.startswith("band:"):
        try:
            from_deg, to_deg = (float(v) for v in spec[len("band:") :].split(","))
        except ValueError:
            raise StationError(
                f"environment {spec!r} must be band:FROM,TO in degrees, like band:20,45"
            ) from None
        return rim_band(height, from_deg, to_deg)
    if spec not in ENVIRONMENTS:
        names = ", ".join([*ENVIRONMENTS, "band:FROM,TO", "file:PATH"])
        raise StationError(f"unknown environment {spec!r}; choose one of {names}")
    return ENVIRONMENTS[spec](height)
