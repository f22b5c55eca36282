"""The data that drivers hand to stages: camera frames, brackets and subject frames.

Frames carry their own metadata (exposure, gain, timestamp, sequence number, source),
so no stage ever has to ask a device what happened. Camera coordinates follow
DESIGN.md: right-handed, +Y up, the camera looks down −Z; image rows grow downwards.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TypeGuard

import numpy as np

from station.core.errors import StationError

__all__ = [
    "EXPOSURE_RANGE_S",
    "Bracket",
    "Frame",
    "Intrinsics",
    "SubjectFrame",
    "check_exposure",
    "check_exposures",
    "check_lens",
    "is_whole",
    "parse_seconds",
]

EXPOSURE_RANGE_S = (1e-7, 1e4)
"""The exposure times a bracket may hold, in seconds: 100 ns (shorter than any shutter) to
10,000 s (2.8 hours). A time outside it is a typo or a unit mistake (``1e-300`` made a junk
EXR, ``1e400`` an OverflowError), so it is refused wherever a time enters: a command line, a
``times.txt``, a manifest, a bracket."""


def check_exposure(seconds: float | Fraction, what: str | None = None) -> float:
    """``seconds`` as a float when it lies in :data:`EXPOSURE_RANGE_S`, else the one-sentence
    error naming ``what`` (as the user wrote it; default: the value)."""
    shortest, longest = EXPOSURE_RANGE_S
    try:
        value = float(seconds)
    except (OverflowError, TypeError, ValueError):
        value = math.nan
    if not shortest <= value <= longest:  # NaN fails too
        shown = str(seconds) if what is None else repr(what)
        raise StationError(
            f"exposure time {shown} s must be positive and finite, from {shortest:g} s to {longest:g} s"
        )
    return value


def check_exposures(exposures_s: Sequence[float]) -> tuple[float, ...]:
    """The exposures as floats, or a clear error for an empty list or a time out of range."""
    if len(exposures_s) == 0:
        raise StationError("a bracket needs at least one exposure time")
    return tuple(check_exposure(value) for value in exposures_s)


def parse_seconds(text: str) -> float:
    """An exposure time written as seconds (``0.004``) or a fraction (``1/250``), within
    :data:`EXPOSURE_RANGE_S`."""
    try:
        exact = Fraction(text.strip())
    except (ValueError, ZeroDivisionError):
        raise StationError(f"{text!r} is not an exposure time in seconds (like 0.004 or 1/250)") from None
    return check_exposure(exact, text)


def check_lens(fx: float, fy: float, cx: float, cy: float) -> None:
    """Refuse a pinhole lens that cannot be: focal lengths that are not positive and finite (0
    divides by zero; a negative one mirrors the image without a word) or a principal point that
    is not finite. What needs the image's size is :class:`Intrinsics`' own check."""
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)):
        raise StationError(f"the lens fx,fy,cx,cy = {fx:g},{fy:g},{cx:g},{cy:g} must be finite numbers")
    if not (fx > 0 and fy > 0):
        raise StationError(
            f"the lens's focal lengths fx = {fx:g}, fy = {fy:g} px must be positive "
            "(zero divides by zero, a negative one mirrors the image)"
        )


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, for an image of ``width`` × ``height``.

    Pixel coordinates follow OpenCV (DESIGN.md): the centre of pixel (column i, row j) is at
    x = i, y = j, so the image spans [−0.5, width − 0.5] and a centred principal point is
    ((width − 1) / 2, (height − 1) / 2). fx, fy, cx, cy mean what ``cv2.calibrateCamera`` and
    ROS camera_info mean, so their intrinsics can be used as they are.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        """The one check every lens passes (a command line, a lens file, ``calib.json``, a
        fixture): :func:`check_lens`, a size of at least one pixel, and the principal point
        inside the image, −0.5 ≤ cx ≤ width − 0.5 and the same for cy (OpenCV's convention)."""
        check_lens(self.fx, self.fy, self.cx, self.cy)
        if not (is_whole(self.width) and is_whole(self.height) and self.width >= 1 and self.height >= 1):
            raise StationError(
                f"an image of {self.width}×{self.height} pixels needs a whole size of at least 1×1"
            )
        if not (-0.5 <= self.cx <= self.width - 0.5 and -0.5 <= self.cy <= self.height - 0.5):
            w, h = self.width, self.height
            raise StationError(
                f"the principal point ({self.cx:g}, {self.cy:g}) px lies outside the {w}×{h} image "
                f"(x from -0.5 to {w - 0.5:g}, y from -0.5 to {h - 0.5:g}, as OpenCV)"
            )

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """x and y of every pixel centre, each (H, W) float64: column i at x = i, row j at y = j."""
        xs, ys = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        return xs, ys

    def view_rays(self) -> np.ndarray:
        """Unit ray direction through each pixel centre, shape (H, W, 3), float64, camera frame."""
        uu, vv = self.pixel_centres()
        rays = np.stack([(uu - self.cx) / self.fx, -(vv - self.cy) / self.fy, -np.ones_like(uu)], axis=-1)
        return rays / np.linalg.norm(rays, axis=-1, keepdims=True)

    def back_project(self, depth_m: np.ndarray) -> np.ndarray:
        """Camera-frame points (H, W, 3) for a z-depth map (distance along the optical axis)."""
        uu, vv = self.pixel_centres()
        return np.stack(
            [(uu - self.cx) / self.fx * depth_m, -(vv - self.cy) / self.fy * depth_m, -depth_m],
            axis=-1,
        )

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (…, 2) of camera-frame points (…, 3) in front of the camera."""
        z = -points[..., 2]
        return np.stack(
            [self.fx * points[..., 0] / z + self.cx, -self.fy * points[..., 1] / z + self.cy],
            axis=-1,
        )

    def to_dict(self) -> dict[str, float | int]:
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "width": self.width,
            "height": self.height,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Intrinsics:
        try:
            lens = {key: float(data[key]) for key in ("fx", "fy", "cx", "cy")}
            return cls(**lens, width=int(data["width"]), height=int(data["height"]))
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise StationError(f"intrinsics {data!r} need numeric fx, fy, cx, cy, width, height") from exc


def is_whole(value: object) -> TypeGuard[int | np.integer]:
    """Whether ``value`` is a whole number (an int, or a numpy integer), not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True)
class Frame:
    """One camera image with the settings it was actually taken with.

    ``pixels`` holds integer codes, shape (H, W, 3), uint8 or uint16, with values
    below ``2**bit_depth``. ``timestamp_s`` is on the monotonic clock.
    """

    pixels: np.ndarray
    bit_depth: int
    exposure_s: float
    gain: float
    timestamp_s: float
    sequence: int
    source_id: str

    @property
    def max_code(self) -> int:
        return (1 << self.bit_depth) - 1


@dataclass(frozen=True)
class Bracket:
    """Frames of one static view at several exposures, sorted by exposure, shortest first."""

    frames: tuple[Frame, ...]

    def __post_init__(self) -> None:
        if not self.frames:
            raise StationError("a bracket needs at least one frame")
        first = self.frames[0]
        for frame in self.frames[1:]:
            if frame.pixels.shape != first.pixels.shape:
                raise StationError(
                    f"bracket frames differ in size: {frame.pixels.shape} against {first.pixels.shape}"
                )
            if frame.bit_depth != first.bit_depth:
                raise StationError(
                    f"bracket frames differ in bit depth: {frame.bit_depth} against {first.bit_depth}"
                )
        check_exposures([f.exposure_s for f in self.frames])
        for frame in self.frames:
            if not (math.isfinite(frame.gain) and frame.gain > 0):
                raise StationError(f"frame {frame.sequence} has gain {frame.gain!r}; it must be positive")
        ordered = tuple(sorted(self.frames, key=lambda f: f.exposure_s * f.gain))
        for a, b in itertools.pairwise(ordered):
            if a.exposure_s * a.gain == b.exposure_s * b.gain:
                raise StationError(
                    f"the bracket holds exposure {a.exposure_s:.6g} s twice; each frame needs its own"
                )
        object.__setattr__(self, "frames", ordered)

    @classmethod
    def of(cls, frames: Sequence[Frame]) -> Bracket:
        return cls(tuple(frames))

    @property
    def exposures_s(self) -> tuple[float, ...]:
        return tuple(f.exposure_s for f in self.frames)

    @property
    def bit_depth(self) -> int:
        return self.frames[0].bit_depth

    @property
    def sequence(self) -> int:
        return self.frames[-1].sequence


@dataclass(frozen=True)
class SubjectFrame:
    """The user at Site B: z-depth in metres (NaN = no subject) and linear RGB texture.

    ``mask`` is True where depth exists; ``texture_rgb`` is float32 (H, W, 3), same size.
    """

    depth_m: np.ndarray
    texture_rgb: np.ndarray
    intrinsics: Intrinsics
    timestamp_s: float
    sequence: int
    source_id: str
    mask: np.ndarray = field(default=None)  # type: ignore[arg-type]  # None: where depth is finite

    def __post_init__(self) -> None:
        if self.mask is None:
            object.__setattr__(self, "mask", np.isfinite(self.depth_m))
        h, w = self.depth_m.shape
        if self.texture_rgb.shape != (h, w, 3):
            raise StationError(
                f"texture of shape {self.texture_rgb.shape} does not match depth of shape {(h, w)}"
            )
        if self.mask.shape != (h, w):
            raise StationError(f"mask of shape {self.mask.shape} does not match depth of shape {(h, w)}")
        if (self.intrinsics.height, self.intrinsics.width) != (h, w):
            raise StationError(
                f"intrinsics are for {self.intrinsics.width}×{self.intrinsics.height}, depth is {w}×{h}"
            )
