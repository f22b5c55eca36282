"""A calibrated multi-camera rig for the visual hull: N colour cameras around the user, and the
virtual camera whose 512×512 depth the hull is computed for (the paper's Site B input).

Every camera, the virtual one included, uses OpenCV's calibration convention, so the numbers of
``cv2.calibrateCamera`` / ``cv2.stereoCalibrate`` go in as they are: a world point X is at
x_cam = R · X + t in the camera's frame (+X right, +Y down, +Z forward), and projects to pixel
(fx · x/z + cx, fy · y/z + cy), pixel (i, j) centred at (i, j). The virtual camera's z is the
station's z-depth, so its depth map, read through the same fx, fy, cx, cy, is a
:class:`~station.core.frames.SubjectFrame` like any other (whose normals come out in the
station's +Y-up, −Z-forward camera frame, DESIGN.md).

A rig is saved as JSON (``format`` ``station-rig``, version 1)::

    {"format": "station-rig", "version": 1,
     "volume_m": {"min": [x, y, z], "max": [x, y, z]},   # where the user can be, world metres
     "virtual": {"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "width": 512, "height": 512,
                 "R": [[...], [...], [...]], "t": [x, y, z]},
     "cameras": [{"name": "cam00", "K": ..., "width": 640, "height": 480,
                  "distortion": [k1, k2, p1, p2, k3], "R": ..., "t": ...,
                  "background": "cam00/background.png",   # the empty scene (a plate), optional
                  "frames": "cam00"}, ...]}                # a folder of captures, or a camera URI

Paths are relative to the rig file. Everything is checked when the rig is loaded or built: each
R a rotation (orthonormal, determinant +1: a singular or mirrored matrix is refused, naming the
camera), finite t, a lens inside its image, distinct camera names, at least two cameras, a
volume of positive size that lies in front of the virtual camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from station.core.errors import StationError
from station.core.formats import load_versioned, save_versioned
from station.core.frames import Intrinsics

__all__ = [
    "FORMAT",
    "MIN_CAMERAS",
    "VERSION",
    "Pose",
    "Rig",
    "RigCamera",
    "RigCapture",
    "load_rig",
    "save_rig",
]

FORMAT = "station-rig"
VERSION = 1
MIN_CAMERAS = 2
"""A hull needs silhouettes from at least two directions to bound depth at all."""
ROTATION_TOLERANCE = 1e-4
"""How far R·Rᵀ may be from the identity (float32 files round to ~1e-7) and still be a rotation."""
DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)
"""The coefficient counts OpenCV's distortion models take."""


@dataclass(frozen=True)
class Pose:
    """World → camera: x_cam = rotation · X + translation (OpenCV's extrinsics)."""

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def checked(cls, rotation: Any, translation: Any, what: str) -> Pose:
        """A pose from nested lists or arrays, refused in one sentence naming ``what``."""
        try:
            r = np.asarray(rotation, dtype=np.float64)
            t = np.asarray(translation, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise StationError(f"{what}: R and t must be numbers (a 3×3 matrix and 3 values)") from None
        if r.shape != (3, 3) or t.shape != (3,):
            raise StationError(f"{what}: R must be 3×3 and t 3 values, not {r.shape} and {t.shape}")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise StationError(f"{what}: R and t must be finite")
        det = float(np.linalg.det(r))
        if abs(det) < 1e-6:
            raise StationError(f"{what}: R is singular (determinant {det:.3g}); it must be a rotation")
        off = float(np.abs(r @ r.T - np.eye(3)).max())
        if off > ROTATION_TOLERANCE or det < 0:
            why = "a mirror (determinant −1)" if det < 0 and off <= ROTATION_TOLERANCE else "not orthonormal"
            raise StationError(f"{what}: R is {why} (R·Rᵀ is {off:.2g} from I); it must be a rotation")
        r.setflags(write=False)
        t.setflags(write=False)
        return cls(r, t)

    @property
    def centre_m(self) -> np.ndarray:
        """The camera's centre in the world, −Rᵀ t."""
        return -self.rotation.T @ self.translation

    def to_camera(self, points_m: np.ndarray) -> np.ndarray:
        """World points (…, 3) in this camera's OpenCV frame."""
        return points_m @ self.rotation.T + self.translation

    def to_dict(self) -> dict[str, Any]:
        return {"R": self.rotation.tolist(), "t": self.translation.tolist()}


@dataclass(frozen=True)
class RigCamera:
    """One calibrated camera of the rig (or the virtual one: no distortion, no images)."""

    name: str
    intrinsics: Intrinsics
    pose: Pose
    distortion: tuple[float, ...] = ()
    """OpenCV's coefficients (k1, k2, p1, p2[, k3, …]); silhouettes are undistorted with them."""
    background: Path | None = None
    frames: str | None = None
    """A folder of captures (one image per capture, in name order) or a camera URI."""

    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix K."""
        k = self.intrinsics
        return np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Pinhole pixel coordinates (…, 2) of world points (…, 3) (undistorted image)."""
        cam = self.pose.to_camera(points_m)
        k = self.intrinsics
        return np.stack(
            [k.fx * cam[..., 0] / cam[..., 2] + k.cx, k.fy * cam[..., 1] / cam[..., 2] + k.cy], -1
        )

    def rays_world(self) -> tuple[np.ndarray, np.ndarray]:
        """This camera's centre (3,) and the unit world direction through each pixel (H, W, 3)."""
        xs, ys = self.intrinsics.pixel_centres()
        k = self.intrinsics
        local = np.stack([(xs - k.cx) / k.fx, (ys - k.cy) / k.fy, np.ones_like(xs)], axis=-1)
        world = local @ self.pose.rotation  # Rᵀ · d for each ray
        return self.pose.centre_m, world / np.linalg.norm(world, axis=-1, keepdims=True)

    def to_dict(self, root: Path | None = None) -> dict[str, Any]:
        k = self.intrinsics
        data: dict[str, Any] = {
            "name": self.name,
            "K": self.matrix.tolist(),
            "width": k.width,
            "height": k.height,
        }
        data |= self.pose.to_dict()
        if self.distortion:
            data["distortion"] = list(self.distortion)
        if self.background is not None:
            data["background"] = _relative(self.background, root)
        if self.frames is not None:
            data["frames"] = self.frames if "://" in self.frames else _relative(Path(self.frames), root)
        return data


@dataclass(frozen=True)
class Rig:
    """The cameras, the virtual camera and the capture volume (an axis-aligned world box)."""

    cameras: tuple[RigCamera, ...]
    virtual: RigCamera
    volume_min_m: np.ndarray
    volume_max_m: np.ndarray
    path: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if len(self.cameras) < MIN_CAMERAS:
            raise StationError(f"a rig needs at least {MIN_CAMERAS} cameras, not {len(self.cameras)}")
        names = [c.name for c in self.cameras]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise StationError(f"the rig names camera {twice[0]!r} more than once")
        low, high = np.asarray(self.volume_min_m, float), np.asarray(self.volume_max_m, float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(np.isfinite(low) & np.isfinite(high)):
            raise StationError("the rig's volume_m needs finite min and max corners of 3 values each")
        if not np.all(high > low):
            raise StationError(
                f"the rig's volume_m is empty: min {low.tolist()} is not below max {high.tolist()}"
            )
        corners = np.array([[(low, high)[(i >> a) & 1][a] for a in range(3)] for i in range(8)])
        in_view = self.virtual.pose.to_camera(corners)
        if np.all(in_view[:, 2] <= 0):
            raise StationError("the rig's volume_m lies behind the virtual camera; check its R and t")
        if np.all(in_view[:, 2] > 0):  # the whole box in front: its image must meet the picture
            pixels = self.virtual.project(corners)
            k = self.virtual.intrinsics
            low_px, high_px = pixels.min(axis=0), pixels.max(axis=0)
            if (
                high_px[0] < -0.5
                or high_px[1] < -0.5
                or low_px[0] > k.width - 0.5
                or low_px[1] > k.height - 0.5
            ):
                raise StationError("the virtual camera does not see the rig's volume_m; check its R and t")
        object.__setattr__(self, "volume_min_m", low)
        object.__setattr__(self, "volume_max_m", high)

    def camera(self, name: str) -> RigCamera:
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise StationError(
            f"the rig has no camera {name!r}; it has {', '.join(c.name for c in self.cameras)}"
        )


@dataclass(frozen=True)
class RigCapture:
    """One capture of the rig: an 8-bit sRGB image (H, W, 3) per camera, in the rig's order."""

    images: tuple[np.ndarray, ...]
    timestamp_s: float
    sequence: int


def load_rig(path: str | Path) -> Rig:
    """The rig in ``path`` (see the module docstring), checked; a one-sentence error otherwise."""
    path = Path(path)
    data = load_versioned(path, FORMAT, VERSION, "rig file")
    root = path.parent
    cameras = data.get("cameras")
    if not isinstance(cameras, list) or not cameras:
        raise StationError(f"rig file {path} lists no cameras")
    if not all(isinstance(entry, dict) for entry in cameras):
        raise StationError(f"rig file {path}: each entry of cameras must be an object")
    volume = data.get("volume_m")
    if not isinstance(volume, dict) or not {"min", "max"} <= volume.keys():
        raise StationError(f"rig file {path} has no volume_m with min and max corners")
    virtual = data.get("virtual")
    if not isinstance(virtual, dict):
        raise StationError(f"rig file {path} has no virtual camera")
    try:
        return Rig(
            cameras=tuple(_camera(entry, k, root) for k, entry in enumerate(cameras)),
            virtual=_camera({"name": "virtual", **virtual}, -1, root, images=False),
            volume_min_m=np.asarray(volume["min"], float),
            volume_max_m=np.asarray(volume["max"], float),
            path=path,
        )
    except (TypeError, ValueError):
        raise StationError(f"rig file {path}: volume_m's corners must be numbers") from None
    except StationError as error:
        raise StationError(f"rig file {path}: {error}") from None


def save_rig(rig: Rig, path: str | Path) -> None:
    """Write ``rig`` to ``path`` (whole or not at all), its image paths relative to the file."""
    root = Path(path).parent
    virtual = rig.virtual.to_dict()
    del virtual["name"]
    fields = {
        "volume_m": {"min": rig.volume_min_m.tolist(), "max": rig.volume_max_m.tolist()},
        "virtual": virtual,
        "cameras": [camera.to_dict(root) for camera in rig.cameras],
    }
    save_versioned(path, FORMAT, VERSION, fields, indent=1)


def _camera(entry: dict[str, Any], index: int, root: Path, *, images: bool = True) -> RigCamera:
    name = str(entry.get("name", f"camera {index}"))
    what = f"camera {name!r}" if images else "the virtual camera"
    missing = [key for key in ("K", "width", "height", "R", "t") if key not in entry]
    if missing:
        raise StationError(f"{what} has no {', '.join(missing)}")
    try:
        k = np.asarray(entry["K"], dtype=np.float64)
        distortion = tuple(float(c) for c in entry.get("distortion", ()))
        width, height = entry["width"], entry["height"]
    except (TypeError, ValueError):
        raise StationError(f"{what}: K and distortion must be numbers") from None
    if k.shape != (3, 3) or k[0, 1] != 0 or np.any(k[2] != (0, 0, 1)) or k[1, 0] != 0:
        raise StationError(f"{what}: K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
    if len(distortion) not in DISTORTION_LENGTHS or not all(np.isfinite(distortion)):
        raise StationError(
            f"{what}: distortion takes {', '.join(map(str, DISTORTION_LENGTHS[1:]))} finite values"
        )
    if not images and any(distortion):
        raise StationError("the virtual camera is a pinhole; it takes no distortion")
    try:
        intrinsics = Intrinsics(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), width, height)
    except StationError as error:
        raise StationError(f"{what}: {error}") from None
    pose = Pose.checked(entry["R"], entry["t"], what)
    background = entry.get("background") if images else None
    frames = entry.get("frames") if images else None
    return RigCamera(
        name=name,
        intrinsics=intrinsics,
        pose=pose,
        distortion=distortion,
        background=None if background is None else root / str(background),
        frames=None if frames is None else (str(frames) if "://" in str(frames) else str(root / str(frames))),
    )


def _relative(path: Path, root: Path | None) -> str:
    if root is None:
        return str(path)
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except ValueError:
        return str(Path(path).resolve())
