"""The moving scene of the fake mirror-ball camera (:mod:`.fake_camera`): its time model and its
ground truth over time.

**Time.** Scene time t (seconds) is 0 at the camera's first grab. Frame k starts at
t_k = k / fps and its exposure covers [t_k, t_k + exposure_s]; its ``timestamp_s`` is the
monotonic time of the first grab + t_k, so timestamps are exact scene times. A paced camera
delivers frame k when its exposure ends in real time, and a consumer late by whole frames gets
the newest frame that has started (k jumps: the frames between are dropped, as a real camera
drops them), so scene time stays real time.

**What moves** (every option is off by default; a still scene is rendered once, as always):

- lamp: on(t) ∈ {0, 1}, a disk of :func:`~.environments.lamp`. It toggles at
  T_n = step_at_s + n · step_period_s (n = 0, 1, …; only T_0 without a period):
  on(t) = lamp XOR (the number of T_n ≤ t is odd).
- flicker: the lamp's radiance × (1 + depth · sin(2π f t)), with f = ``flicker_hz`` the
  frequency of the light (twice the mains: 100 Hz on 50 Hz mains). A frame sees its exact mean
  over the exposure, with ω = 2πf:
  (1/e) Σ over the lit spans [u, v] of (v − u) + depth · (cos ωu − cos ωv) / ω.
  An exposure of whole periods sees none of it.
- sun: the ``sky``'s sun turned right-handedly about +Y by sun_speed_deg_s · t (its azimuth φ
  falls at that rate, its elevation stays), placed at mid-exposure.
- dimming: the whole environment × (1 − dim_per_s)^t, t at mid-exposure.
- occluder: a dark bar of the image's full height, ``occluder_width_px`` wide, of radiance
  ``occluder_radiance``, between the camera and the ball (the environment does not change).
  Its left edge is at x = −0.5 + occluder_speed_px_s · t px (OpenCV's pixel convention), modulo
  the image's width: it wraps around. A pixel sees its exact mean coverage c over the exposure
  (the box overlap integrated in closed form) and radiance (1 − c) · scene + c · occluder, taking
  the product's mean as the product of the means (exact unless the lamp toggles or flickers
  while the bar crosses the pixel).

**Layers.** Rendering is linear in the environment, E(t) = dim(t) · (base + on(t) · lamp +
sun(t)), so the base and lamp layers are rendered once at open and a frame only weights them.
The moving sun's layer is recomputed per frame, cheaply: the supersampled rays whose reflected
direction lies in the sun's band of elevation are kept at open, and each frame samples the sun
alone (:func:`~.environments.sun_disk`) along those within a few degrees of it.

:class:`~.fake_scene_time.SceneTime` (its own module) is the time model; :class:`MovingScene`
holds the layers and answers the truth API that the camera exposes (``truth_environment``,
``truth_layers``, ``truth_radiance``, ``occluder_coverage``, ``step_times``, ``lamp_on``,
``frame_time``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from station.core.envmap import latlong_directions, latlong_elevations, sample_latlong
from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry, reflect_view_rays
from station.drivers.environments import (
    SUN_DIRECTION,
    SUN_RADIUS_RAD,
    SUN_RGB,
    disk_radiance,
    lamp,
    load_environment,
)
from station.drivers.fake_scene_time import SceneTime

__all__ = ["MovingScene", "build_scene", "render"]


LAMP_SHOWS = 0.01
"""An image pixel shows the lamp where the lamp layer gives it this share of its brightest pixel."""


@dataclass(frozen=True)
class _SunRays:
    """The supersampled rays whose reflected direction may see the moving sun: directions
    (M, 3), flat pixel index (M,) and weight (M,): the ball's reflectance (or 1 past it) / n²."""

    directions: np.ndarray
    pixel: np.ndarray
    weight: np.ndarray


def render(
    environment: np.ndarray,
    intrinsics: Intrinsics,
    ball: BallGeometry,
    supersample: int,
    reflectance: float,
    keep: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, _SunRays | None]:
    """Radiance per pixel (H, W, C) of a lat-long map with any C channels, averaged over
    supersample² rays, the mask of pixels on the ball and, with ``keep`` (lo, hi), the rays whose
    reflected direction has lo ≤ y ≤ hi.

    The ball returns ``reflectance`` of the light (a real chrome ball about 0.6); with 1 its
    outline is only a kink in the image, since its rim reflects what lies just behind it.
    """
    n = supersample
    offsets = (np.arange(n) + 0.5) / n - 0.5
    total = np.zeros((intrinsics.height, intrinsics.width, environment.shape[-1]))
    hits = np.zeros((intrinsics.height, intrinsics.width))
    kept: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for dy in offsets:
        for dx in offsets:
            shifted = Intrinsics(
                intrinsics.fx,
                intrinsics.fy,
                intrinsics.cx - dx,
                intrinsics.cy - dy,
                intrinsics.width,
                intrinsics.height,
            )
            directions, hit = reflect_view_rays(shifted.view_rays(), ball)
            factor = np.where(hit, reflectance, 1.0)
            total += sample_latlong(environment, directions) * factor[..., None]
            hits += hit
            if keep is not None:
                inside = (directions[..., 1] >= keep[0]) & (directions[..., 1] <= keep[1])
                kept.append((directions[inside], np.flatnonzero(inside), factor[inside] / n**2))
    rays = None
    if keep is not None:
        d, p, w = (np.concatenate(part) for part in zip(*kept, strict=True))
        rays = _SunRays(d, p, w.astype(np.float32))
    return (total / n**2).astype(np.float32), hits == n**2, rays


class _MovingSun:
    """The sun alone, turning about +Y: its lat-long layer at any size, and its image."""

    def __init__(self, time: SceneTime, strength: float, env_height: int) -> None:
        self.time, self.strength, self.env_height = time, strength, env_height
        self.rays: _SunRays | None = None
        self._grids: dict[int, tuple[np.ndarray, slice]] = {}
        self._last: dict[int, tuple[float, np.ndarray]] = {}
        elevation = float(np.arcsin(SUN_DIRECTION[1]))
        self._elevation = elevation
        margin = self._ray_margin(env_height)
        self.keep = (
            float(np.sin(max(elevation - margin, -np.pi / 2))),
            float(np.sin(min(elevation + margin, np.pi / 2))),
        )

    @staticmethod
    def _ray_margin(height: int) -> float:
        """A ray farther than this from the sun samples no texel the sun touches: the disk, the
        texels near enough to be tested (4π/H) and a bilinear footprint (√2 π/H)."""
        return SUN_RADIUS_RAD + 6.0 * np.pi / height

    def _grid(self, height: int) -> tuple[np.ndarray, slice]:
        """Texel directions at ``height`` and the rows the sun's disk may touch."""
        if height not in self._grids:
            near = (
                np.abs(latlong_elevations(height) - self._elevation) <= SUN_RADIUS_RAD + 5.0 * np.pi / height
            )
            rows = np.flatnonzero(near)
            self._grids[height] = (
                latlong_directions(2 * height, height),
                slice(int(rows[0]), int(rows[-1]) + 1),
            )
        return self._grids[height]

    def layer(self, t_s: float, height: int) -> np.ndarray:
        """The sun-only lat-long map (height, 2·height, 3) float32 at t_s (the last one is cached)."""
        last = self._last.get(height)
        if last is not None and last[0] == t_s:
            return last[1]
        dirs, rows = self._grid(height)
        out = np.zeros((height, 2 * height, 3), dtype=np.float32)
        out[rows] = disk_radiance(
            dirs, self.time.sun_direction(t_s), SUN_RADIUS_RAD, self.strength * SUN_RGB, rows
        )
        self._last[height] = (t_s, out)
        return out

    def image(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The sun's image radiance at t_s, sparse: flat pixel indices (P,) and RGB (P, 3) float32."""
        assert self.rays is not None
        r = self.rays
        near = np.flatnonzero(
            r.directions @ self.time.sun_direction(t_s) > np.cos(self._ray_margin(self.env_height))
        )
        values = sample_latlong(self.layer(t_s, self.env_height), r.directions[near]) * r.weight[near, None]
        pixels, inverse = np.unique(r.pixel[near], return_inverse=True)
        summed = np.stack(
            [np.bincount(inverse, values[:, c], minlength=len(pixels)) for c in range(3)], axis=-1
        )
        return pixels, summed.astype(np.float32)


class MovingScene:
    """Ground truth over time of the fake's scene: the truth API (see the module docstring).

    Arrays it returns are shared with the camera (the layers that do not change are the same
    objects on every call, so a consumer may cache work on them by identity): do not modify them.
    """

    def __init__(
        self,
        time: SceneTime,
        layers: list[np.ndarray],
        images: list[np.ndarray],
        *,
        sun: _MovingSun | None = None,
        lamp_radiance: float = 0.0,
        occluder_radiance: float = 0.0,
    ) -> None:
        self.time = time
        self._layers, self._images, self._sun = layers, images, sun
        self._lamp_radiance, self._occluder_radiance = lamp_radiance, occluder_radiance
        self._resized: dict[tuple[int, int], np.ndarray] = {}
        self._still: np.ndarray | None = None
        if not time.moving:  # one image for every frame: the base itself when there is no lamp
            self._still = self._image(0.0, 1.0, 1.0) if time.lamp else images[0]

    @property
    def moving(self) -> bool:
        return self.time.moving

    @property
    def shape(self) -> tuple[int, int]:
        """The image's (H, W)."""
        return self._images[0].shape[:2]

    # the time model, for the camera's truth API
    def frame_time(self, k: int) -> float:
        return self.time.frame_time(k)

    def step_times(self, until_s: float) -> list[float]:
        return self.time.step_times(until_s)

    def lamp_on(self, t_s: float) -> bool:
        return self.time.lamp_on(t_s)

    def _static(self, index: int, height: int | None) -> np.ndarray:
        """Layer ``index`` at ``height``: the base resampled (INTER_AREA), the lamp rendered there."""
        layer = self._layers[index]
        if height is None or height == layer.shape[0]:
            return layer
        if (index, height) not in self._resized:
            if index == 0:
                resized = cv2.resize(layer, (2 * height, height), interpolation=cv2.INTER_AREA)
            else:
                resized = lamp(height, self._lamp_radiance)
            self._resized[index, height] = resized
        return self._resized[index, height]

    def truth_layers(self, t_s: float, height: int | None = None) -> list[tuple[float, np.ndarray]]:
        """Weights and lat-long layers (h, 2h, 3) whose weighted sum is :meth:`truth_environment`:
        the base, the lamp (if any) and the moving sun (if any; the only layer that changes)."""
        dim = self.time.dim(t_s)
        out = [(dim, self._static(0, height))]
        if self.time.has_lamp:
            out.append((dim * float(self.time.lamp_on(t_s)), self._static(1, height)))
        if self._sun is not None:
            out.append((dim, self._sun.layer(t_s, height or self._layers[0].shape[0])))
        return out

    def truth_environment(self, t_s: float, height: int | None = None) -> np.ndarray:
        """The true lat-long radiance (h, 2h, 3) float32 at t_s: the lamp at its mean (flicker
        averaged out, what an eye sees), no occluder; ``height`` resamples it."""
        (weight, first), *rest = self.truth_layers(t_s, height)
        env = np.float32(weight) * first
        for weight, layer in rest:
            if weight:
                env += np.float32(weight) * layer
        return env

    def _image(self, t_s: float, dim: float, lamp_weight: float) -> np.ndarray:
        """The image radiance of dim · (base + lamp_weight · lamp + sun(t_s)), without the occluder."""
        radiance = self._images[0] * np.float32(dim)
        if lamp_weight:
            radiance += np.float32(dim * lamp_weight) * self._images[1]
        if self._sun is not None:
            pixels, values = self._sun.image(t_s)
            radiance.reshape(-1, 3)[pixels] += np.float32(dim) * values
        return radiance

    def radiance_at(self, t_s: float) -> np.ndarray:
        """The image radiance (H, W, 3) of :meth:`truth_environment` at t_s (no occluder, no flicker)."""
        return self._image(t_s, self.time.dim(t_s), float(self.time.lamp_on(t_s)))

    def truth_radiance(self, start_s: float, exposure_s: float) -> np.ndarray:
        """The mean image radiance (H, W, 3) float32 over the exposure, occluder and flicker
        included: exactly what the camera's sensor integrates for that window."""
        if self._still is not None:
            return self._still
        mid = start_s + 0.5 * exposure_s
        lamp_weight = self.time.lamp_mean(start_s, exposure_s) if self.time.has_lamp else 0.0
        radiance = self._image(mid, self.time.dim(mid), lamp_weight)
        cover = self.time.occluder_columns(start_s, exposure_s)
        columns = np.flatnonzero(cover)
        if len(columns):
            c = cover[columns].astype(np.float32)[None, :, None]
            radiance[:, columns] = radiance[:, columns] * (1 - c) + c * np.float32(self._occluder_radiance)
        return radiance

    def lamp_masks(self, height: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Where the lamp shows: the image's pixels (H, W) and the map's texels (h, 2h) at ``height``."""
        if not self.time.has_lamp:
            raise StationError("this scene has no lamp (lamp=1 or step_at_s gives it one)")
        pixels = self._images[1].max(axis=-1) > LAMP_SHOWS * self._images[1].max()
        return pixels, self._static(1, height).max(axis=-1) > 0

    def occluder_coverage(self, start_s: float, exposure_s: float) -> np.ndarray:
        """Mean fraction (H, W) in [0, 1] of each pixel that the occluder covers over the exposure."""
        columns = self.time.occluder_columns(start_s, exposure_s)
        return np.repeat(columns[None, :], self.shape[0], axis=0)


def build_scene(
    time: SceneTime,
    *,
    env: str,
    env_height: int,
    sun: float,
    lamp_radiance: float,
    occluder_radiance: float,
    intrinsics: Intrinsics,
    ball: BallGeometry,
    supersample: int,
    reflectance: float,
) -> tuple[MovingScene, np.ndarray]:
    """Load the environment, render its layers and return the scene and the ball's mask."""
    if time.sun_speed_deg_s != 0 and env != "sky":
        raise StationError(f"sun_speed_deg_s={time.sun_speed_deg_s} moves the sky's sun, so it needs env=sky")
    if not (np.isfinite(lamp_radiance) and lamp_radiance > 0):
        raise StationError(f"lamp_radiance={lamp_radiance} must be positive and finite")
    if not (np.isfinite(occluder_radiance) and occluder_radiance >= 0):
        raise StationError(f"occluder_radiance={occluder_radiance} must be finite and not negative")
    moving_sun = _MovingSun(time, sun, env_height) if time.sun_speed_deg_s != 0 else None
    base = load_environment(env, env_height, 0.0 if moving_sun else sun)
    layers = [base]
    if time.has_lamp:
        layers.append(lamp(base.shape[0], lamp_radiance))
    stacked = layers[0] if len(layers) == 1 else np.concatenate(layers, axis=-1)
    keep = moving_sun.keep if moving_sun else None
    radiance, mask, rays = render(stacked, intrinsics, ball, supersample, reflectance, keep)
    images = [np.ascontiguousarray(radiance[..., i : i + 3]) for i in range(0, radiance.shape[-1], 3)]
    if moving_sun is not None:
        moving_sun.rays = rays
    scene = MovingScene(
        time, layers, images, sun=moving_sun, lamp_radiance=lamp_radiance, occluder_radiance=occluder_radiance
    )
    return scene, mask
