"""A simulated visual-hull rig: N calibrated colour cameras around the fake body, the virtual
camera, and the exact truth. It is the Site B input of Matusik, Buehler, Raskar, Gortler and
McMillan (2000), "Image-Based Visual Hulls": silhouettes by background subtraction, and the hull
seen from a virtual camera.

World frame (metres): the body's rest frame of :mod:`~station.drivers.fake_subject`. The body
origin (on the torso's axis at shoulder height) is the world origin, +Y is up and +Z is the way
the user faces, so +X is the user's left. Azimuths are measured about +Y from +Z towards +X.
Camera k (``camNN``) stands on a ring of ``ring_radius_m`` at height ``ring_height_m``, at azimuth
(k + ½) · 360° / N, and looks at the centre of the body's box. The default 0.5 m is above the
head, so each camera looks slightly down. Each camera's R maps world up to its −Y, since OpenCV's
image y points down (:mod:`station.core.rig`). The virtual camera looks level at the body origin
from ``virtual_distance_m`` at ``virtual_azimuth_deg``. Its default 0° is in front of the user,
midway between cam(N−1) and cam00, like the paper's user facing a screen. There, with the default
1.3 m and 1.6 · size focal length, it is exactly :class:`~.fake_subject.FakeSubject`'s camera.

Each capture casts every camera's rays at the swaying body with :func:`~.fake_subject.cast_body`,
one ray through each pixel centre and no anti-aliasing, so the silhouettes are exact per pixel.
The body's albedo (:func:`~.fake_subject.body_albedo`) is shaded with a fixed Lambert light plus
ambient, sRGB-encoded to 8 bits and laid over that camera's background plate. The plate is an
empty room: a lit wall, a floor and panels, all sage green (green the largest channel, which
the body's blue shirt and skin never have). So without options an image differs from its plate
exactly on the body. Every imperfection is an option and defaults to off:

- ``noise``: Gaussian sensor noise of σ = ``noise_codes`` on the images' 8-bit codes. The
  plates stay clean, as the mean of many empty frames would be.
- ``camouflage``: each plate has a shirt-coloured panel half behind the torso and a
  skin-coloured one half behind the head, so a plate difference has holes there.
- ``calibration_error_deg`` / ``calibration_error_mm``: :attr:`FakeRig.rig`, what the site
  believes, turns each camera by exactly that angle about a random axis and moves its centre by
  exactly that distance in a random direction. The images are rendered with
  :attr:`FakeRig.true_rig`.
- ``distortion``: OpenCV's (k1, k2, p1, p2, k3). Each pixel's ray is its centre undistorted by
  ``cv2.undistortPoints``, so the images are what ``cv2.projectPoints`` with these coefficients
  predicts. Both rigs report the coefficients.

All randomness comes from ``seed``. :func:`write_rig_folder` writes captures as a rig folder a
site could have: ``rig.json``, ``camNN/background.png`` and ``camNN/000000.png``, …
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from station.core.atomic import atomic_folder
from station.core.colour import srgb8_exact
from station.core.errors import StationError
from station.core.frames import Intrinsics, is_whole
from station.core.imageio import write_image
from station.core.rig import MIN_CAMERAS, Rig, RigCamera, RigCapture, save_rig
from station.drivers.fake_rig_geometry import lens_rays, looking_at, miscalibrated, on_ring, world_rays
from station.drivers.fake_subject import (
    BODY,
    BODY_CENTRE_M,
    FOCAL_PER_PIXEL,
    BodyHits,
    BodyPose,
    body_albedo,
    cast_body,
    sway,
)

__all__ = ["RIG_FILE", "FakeRig", "RigTruth", "write_rig_folder"]

RIG_FILE = "rig.json"
LIGHT_DIRECTION = np.array([0.4, 0.8, 0.45]) / np.linalg.norm([0.4, 0.8, 0.45])
"""The world direction towards the fixed light: above, in front and to the user's left."""
AMBIENT = 0.35
DIFFUSE = 0.65
"""Shading = AMBIENT + DIFFUSE · max(0, n · LIGHT_DIRECTION), times the albedo."""
VOLUME_MARGIN_M = 0.15
"""How far the capture volume reaches beyond the body's rest box on every side (the sway
moves no point of the body by more than about 0.05 m)."""
FOCAL_PER_HEIGHT = 1.5
"""The ring cameras' default focal length per pixel of image height: the volume fills about
two thirds of the height from 2.2 m."""
CAMOUFLAGE_LIT = 0.5
"""The n · L at which a camouflage panel matches the shaded body part."""


@dataclass(frozen=True)
class RigTruth:
    """The exact answer for one capture. ``silhouettes`` holds, per camera, where the body is in
    the image (bool). The rest is seen from the virtual camera: ``depth_m`` is its z-depth along
    OpenCV +Z (float64, NaN off the body). ``normals`` are unit vectors in the station's camera
    frame (+Y up, −Z forward, like FakeSubject's truth; float64, NaN off the body). ``mask`` marks
    the body. ``albedo_rgb`` is the linear RGB albedo (float32, 0 off the body). ``points_m`` are
    the world hit points (NaN off the body). ``part`` is the index in
    :data:`~.fake_subject.BODY` of the ellipsoid each pixel shows (−1: none)."""

    silhouettes: tuple[np.ndarray, ...]
    depth_m: np.ndarray
    normals: np.ndarray
    mask: np.ndarray
    albedo_rgb: np.ndarray
    points_m: np.ndarray
    part: np.ndarray


class FakeRig:
    """The simulated rig; ``read()`` never ends. See the module docstring for the geometry."""

    def __init__(
        self,
        *,
        views: int = 8,
        width: int = 640,
        height: int = 480,
        focal_px: float | None = None,
        ring_radius_m: float = 2.2,
        ring_height_m: float = 0.5,
        virtual_size: int = 512,
        virtual_azimuth_deg: float = 0.0,
        virtual_distance_m: float = float(-BODY_CENTRE_M[2]),
        motion: bool = True,
        fps: float = 30.0,
        noise: bool = False,
        noise_codes: float = 2.0,
        camouflage: bool = False,
        calibration_error_deg: float = 0.0,
        calibration_error_mm: float = 0.0,
        distortion: tuple[float, float, float, float, float] | None = None,
        seed: int = 0,
    ) -> None:
        _check_options(
            views,
            (width, height, virtual_size),
            ring_height_m,
            virtual_azimuth_deg,
            fps,
            noise_codes,
            calibration_error_deg,
            calibration_error_mm,
        )
        self.motion, self.fps, self.noise_codes = motion, fps, noise_codes if noise else 0.0
        self._noise = np.random.default_rng([seed, 3])
        focal = focal_px if focal_px is not None else FOCAL_PER_HEIGHT * height
        lens = Intrinsics(focal, focal, (width - 1) / 2, (height - 1) / 2, width, height)
        self._true_rig = _ring_rig(
            views,
            lens,
            distortion,
            (ring_radius_m, ring_height_m),
            (virtual_size, virtual_azimuth_deg, virtual_distance_m),
        )
        cameras, virtual = self._true_rig.cameras, self._true_rig.virtual
        self._rig = miscalibrated(
            self._true_rig, calibration_error_deg, calibration_error_mm, np.random.default_rng([seed, 1])
        )
        shared_lens = lens_rays(cameras[0])  # the ring's cameras share one lens
        self._rays = tuple(world_rays(camera, shared_lens) for camera in cameras)
        self._virtual_rays = virtual.rays_world()
        room = np.random.default_rng([seed, 2])
        plates = [_room_plate(width, height, room) for _ in cameras]
        if camouflage:
            plates = [_camouflaged(plate, camera) for plate, camera in zip(plates, cameras, strict=True)]
        for plate in plates:
            plate.setflags(write=False)
        self._backgrounds = tuple(plates)
        self._index = 0
        self._truth: RigTruth | None = None

    @property
    def rig(self) -> Rig:
        """The calibration the site believes (the true one moved by the calibration error)."""
        return self._rig

    @property
    def true_rig(self) -> Rig:
        """The calibration the images are rendered with."""
        return self._true_rig

    @property
    def backgrounds(self) -> tuple[np.ndarray, ...]:
        """Each camera's empty-scene plate, 8-bit sRGB (H, W, 3), read-only."""
        return self._backgrounds

    @property
    def truth(self) -> RigTruth:
        """The exact silhouettes and virtual view of the capture read last."""
        if self._truth is None:
            raise StationError("the fake rig knows the truth of a capture only once it is read")
        return self._truth

    def pose(self, index: int) -> BodyPose:
        """The body at capture ``index``: at the world origin, in the :func:`sway` (or still)."""
        body_rot, head_rot = sway(index / self.fps if self.motion else 0.0)
        return BodyPose(np.zeros(3), body_rot, head_rot)

    def read(self) -> RigCapture:
        """The next capture, its :attr:`truth` with it."""
        pose = self.pose(self._index)
        images, silhouettes = [], []
        for (centre, rays), plate in zip(self._rays, self._backgrounds, strict=True):
            hits = cast_body(centre, rays, pose)
            on = hits.part >= 0
            image = plate.copy()
            image[on] = srgb8_exact(_shaded(hits, on))
            images.append(self._noisy(image))
            silhouettes.append(on)
        self._truth = self._virtual_truth(pose, tuple(silhouettes))
        capture = RigCapture(tuple(images), time.monotonic(), self._index)
        self._index += 1
        return capture

    def _virtual_truth(self, pose: BodyPose, silhouettes: tuple[np.ndarray, ...]) -> RigTruth:
        virtual = self._true_rig.virtual
        hits = cast_body(*self._virtual_rays, pose)
        opencv_to_station = np.array([1.0, -1.0, -1.0])
        return RigTruth(
            silhouettes=silhouettes,
            depth_m=virtual.pose.to_camera(hits.points_m)[..., 2],
            normals=(hits.normals @ virtual.pose.rotation.T) * opencv_to_station,
            mask=hits.part >= 0,
            albedo_rgb=body_albedo(hits.part, hits.points_m[..., 1]),
            points_m=hits.points_m,
            part=hits.part,
        )

    def _noisy(self, image: np.ndarray) -> np.ndarray:
        if self.noise_codes == 0:
            return image
        codes = image + self._noise.normal(0.0, self.noise_codes, image.shape)
        return np.clip(np.rint(codes), 0, 255).astype(np.uint8)


def _ring_rig(
    views: int,
    lens: Intrinsics,
    distortion: tuple[float, float, float, float, float] | None,
    ring: tuple[float, float],
    virtual_view: tuple[int, float, float],
) -> Rig:
    """The true rig: ``views`` cameras of ``lens`` on a ring (radius, height) looking at the body's
    box, and the virtual camera (size, azimuth, distance) looking level at the body origin."""
    coefficients = () if distortion is None else tuple(float(c) for c in distortion)
    if not (len(coefficients) in (0, 5) and np.all(np.isfinite(coefficients))):
        raise StationError(f"distortion={distortion!r} must be 5 finite numbers (k1, k2, p1, p2, k3)")
    low, high = _body_box()
    volume_min_m, volume_max_m = low - VOLUME_MARGIN_M, high + VOLUME_MARGIN_M
    (radius_m, height_m), (size, azimuth_deg, distance_m) = ring, virtual_view
    _check_reach(volume_min_m, volume_max_m, radius_m, distance_m)
    target = (low + high) / 2
    cameras = tuple(
        RigCamera(
            f"cam{k:02d}",
            lens,
            looking_at(on_ring((k + 0.5) * 360.0 / views, radius_m, height_m), target),
            coefficients,
        )
        for k in range(views)
    )
    focal = FOCAL_PER_PIXEL * size
    virtual = RigCamera(
        "virtual",
        Intrinsics(focal, focal, (size - 1) / 2, (size - 1) / 2, size, size),
        looking_at(on_ring(azimuth_deg, distance_m, 0.0), np.zeros(3)),
    )
    return Rig(cameras, virtual, volume_min_m, volume_max_m)


def _check_options(
    views: int,
    sizes: tuple[int, int, int],
    ring_height_m: float,
    virtual_azimuth_deg: float,
    fps: float,
    noise_codes: float,
    calibration_error_deg: float,
    calibration_error_mm: float,
) -> None:
    """One sentence for the first option of :class:`FakeRig` that cannot make a rig."""
    if not (is_whole(views) and views >= MIN_CAMERAS):
        raise StationError(f"a rig of views={views!r} cameras cannot bound a hull; use at least 2")
    for what, size in zip(("width", "height", "virtual_size"), sizes, strict=True):
        if not (is_whole(size) and size >= 8):
            raise StationError(f"{what}={size!r} is too small for an image; use at least 8 pixels")
    for what, value, ok, needs in (
        ("ring_height_m", ring_height_m, True, "a finite number"),
        ("virtual_azimuth_deg", virtual_azimuth_deg, True, "a finite number"),
        ("fps", fps, fps > 0, "positive and finite"),
        ("noise_codes", noise_codes, noise_codes >= 0, "finite and not negative"),
        ("calibration_error_mm", calibration_error_mm, calibration_error_mm >= 0, "finite and not negative"),
        ("calibration_error_deg", calibration_error_deg, 0 <= calibration_error_deg <= 45, "from 0 to 45"),
    ):
        if not (ok and np.isfinite(value)):
            raise StationError(f"{what}={value!r} must be {needs}")


def _check_reach(low: np.ndarray, high: np.ndarray, ring_radius_m: float, virtual_distance_m: float) -> None:
    """Refuse a camera inside the capture volume: nearer the vertical axis than its half-diagonal."""
    reach_m = float(np.hypot(*np.maximum(-low, high)[[0, 2]]))
    for what, metres in (("ring_radius_m", ring_radius_m), ("virtual_distance_m", virtual_distance_m)):
        if not (np.isfinite(metres) and metres > reach_m):
            raise StationError(
                f"{what}={metres!r} puts a camera inside the capture volume; use over {reach_m:.2f} m"
            )


def write_rig_folder(rig: FakeRig, folder: str | Path, *, captures: int = 1) -> Path:
    """Write the next ``captures`` of ``rig`` as a rig folder (the module docstring) and return
    its ``rig.json``. The folder appears whole or not at all, and an existing one is refused."""
    if not (is_whole(captures) and captures >= 1):
        raise StationError(f"captures={captures!r} must be a whole number of at least 1")
    folder = Path(folder)
    with atomic_folder(folder, advice="choose a new folder for the rig") as work:
        cameras = []
        for camera, plate in zip(rig.rig.cameras, rig.backgrounds, strict=True):
            write_image(work / camera.name / "background.png", plate)
            cameras.append(
                dataclasses.replace(
                    camera, background=work / camera.name / "background.png", frames=str(work / camera.name)
                )
            )
        for _ in range(captures):
            capture = rig.read()
            for camera, image in zip(cameras, capture.images, strict=True):
                write_image(work / camera.name / f"{capture.sequence:06d}.png", image)
        save_rig(dataclasses.replace(rig.rig, cameras=tuple(cameras)), work / RIG_FILE)
    return folder / RIG_FILE


def _body_box() -> tuple[np.ndarray, np.ndarray]:
    """The corners of the box around the body at rest (world metres)."""
    centres = np.array([piece.centre for piece in BODY])
    radii = np.array([piece.radii for piece in BODY])
    return (centres - radii).min(axis=0), (centres + radii).max(axis=0)


def _shaded(hits: BodyHits, on: np.ndarray) -> np.ndarray:
    """Linear RGB of the body where ``on``: albedo × (ambient + Lambert under the fixed light)."""
    albedo = body_albedo(hits.part[on], hits.points_m[on][:, 1])
    lambert = np.maximum(hits.normals[on] @ LIGHT_DIRECTION, 0.0)
    return albedo * (AMBIENT + DIFFUSE * lambert)[:, None]


def _room_plate(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """An empty sage-green room, 8-bit sRGB: a wall lit from above, a darker floor, and panels
    with a fine grain. Every colour is green × (r, 1, b) with r, b ≤ 0.8 and green ≥ 0.06, so
    green's code exceeds the other two by several codes (8 or more)."""
    xs, ys = np.meshgrid(np.linspace(0.0, 1.0, width), np.linspace(0.0, 1.0, height))
    horizon = rng.uniform(0.65, 0.8)
    green = np.where(ys < horizon, 0.42 - 0.2 * ys + 0.06 * xs, 0.16 + 0.1 * (ys - horizon))
    tint = np.broadcast_to(np.array([0.78, 1.0, 0.72]), (height, width, 3)).copy()
    for _ in range(rng.integers(3, 6)):
        w, h = rng.uniform(0.08, 0.25), rng.uniform(0.1, 0.35)
        left, top = rng.uniform(0.0, 1.0 - w), rng.uniform(0.0, horizon - h)
        inside = (xs >= left) & (xs < left + w) & (ys >= top) & (ys < top + h)
        grain = 1.0 + 0.08 * np.sin(2 * np.pi * rng.uniform(20, 60) * xs[inside])
        green[inside] = rng.uniform(0.08, 0.5) * grain
        tint[inside] = (rng.uniform(0.45, 0.8), 1.0, rng.uniform(0.45, 0.8))
    return srgb8_exact(np.maximum(green, 0.06)[..., None] * tint)


def _camouflaged(plate: np.ndarray, camera: RigCamera) -> np.ndarray:
    """``plate`` with a shirt-coloured panel half behind the torso (to its image right) and a
    skin-coloured one half behind the head (to its image left), as this camera sees the body at rest."""
    k = camera.intrinsics
    painted = plate.copy()
    for name, side in (("torso", 1), ("head", -1)):
        piece = next(p for p in BODY if p.name == name)
        u, v = camera.project(np.asarray(piece.centre))
        depth_m = float(camera.pose.to_camera(np.asarray(piece.centre))[2])
        half_w, half_h = k.fx * piece.radii[0] / depth_m, k.fy * piece.radii[1] / depth_m
        columns = sorted((u, u + side * 1.2 * half_w))
        rows = slice(max(int(v - 0.7 * half_h), 0), max(int(v + 0.7 * half_h), 0))
        colour = np.asarray(piece.albedo_rgb) * (AMBIENT + DIFFUSE * CAMOUFLAGE_LIT)
        painted[rows, max(int(columns[0]), 0) : max(int(columns[1]), 0)] = srgb8_exact(colour)
    return painted
