"""The colour cameras of a rig file, read together: one image per camera per capture.

Each camera's ``frames`` in the rig file is either a folder of captures (one 8-bit RGB image
per capture, in name order, every camera holding as many) or a camera URI whose frames are
grabbed as they come (``v4l2:///dev/video2``, ``usb://…``: the station's own camera drivers,
at the exposure they hold). Its ``background`` is the plate of the empty scene. Whatever is
missing or does not fit the rig (a camera with no frames, a folder with a different number of
captures, an image or a plate of another size than the camera's calibration) is refused in
one sentence naming the camera, before the first capture is read.
"""

from __future__ import annotations

import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from station.core.errors import StationError
from station.core.imageio import read_image
from station.core.rig import Rig, RigCamera, RigCapture
from station.drivers.camera import Camera
from station.drivers.replay import PlaybackCursor
from station.drivers.sources import open_camera

__all__ = ["RigFrames", "read_plate"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


def read_plate(camera: RigCamera) -> np.ndarray:
    """The camera's background plate as 8-bit RGB of the camera's size, or one sentence why not."""
    if camera.background is None:
        raise StationError(f"rig camera {camera.name!r} has no background plate")
    return _rgb8(camera, camera.background, "background plate")


class RigFrames:
    """One :class:`RigCapture` per :meth:`read` from the rig's cameras; use as a context manager."""

    def __init__(self, rig: Rig, *, pace: float = 0.0, loop: bool = False) -> None:
        if not (pace >= 0 and np.isfinite(pace)):
            raise StationError(f"the rig's pace={pace} must be captures per second (0: as fast as read)")
        self.rig = rig
        self._stack = ExitStack()
        try:
            self._open(rig)
        except BaseException:
            self._stack.close()  # the cameras opened before the one that failed
            raise
        self.paced = pace > 0 or self.captures is None
        stamps = [k / pace if pace > 0 else 0.0 for k in range(self.captures or 1)]
        self._cursor = PlaybackCursor(
            "rig",
            stamps,
            pace=pace > 0,
            loop=loop or self.captures is None,
            loop_gap_s=1 / pace if pace > 0 else None,
        )
        self._sequence = 0

    def _open(self, rig: Rig) -> None:
        """Open each camera's frames, and check that the folders hold as many captures."""
        self._folders: list[list[Path]] = []
        self._cameras: list[Camera | None] = []
        for camera in rig.cameras:
            if camera.frames is None:
                raise StationError(
                    f"rig camera {camera.name!r} names no frames (a folder of captures or a URI)"
                )
            if "://" in camera.frames:
                self._cameras.append(self._stack.enter_context(open_camera(camera.frames)))
                self._folders.append([])
            else:
                self._cameras.append(None)
                self._folders.append(_captures(camera))
        counts = {
            len(paths) for paths, device in zip(self._folders, self._cameras, strict=True) if device is None
        }
        if len(counts) > 1:
            named = ", ".join(
                f"{c.name} {len(p)}"
                for c, p, d in zip(rig.cameras, self._folders, self._cameras, strict=True)
                if d is None
            )
            raise StationError(f"the rig's frame folders hold different numbers of captures ({named})")
        self.captures = counts.pop() if counts else None
        """Captures in the folders (None: every camera is live)."""

    def __enter__(self) -> RigFrames:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()

    def read(self) -> RigCapture:
        """The next capture (:class:`~station.core.errors.EndOfStream` after a folder's last)."""
        index = self._cursor.next_index()
        images = []
        for camera, paths, device in zip(self.rig.cameras, self._folders, self._cameras, strict=True):
            if device is not None:
                frame = device.grab()
                images.append(_fit(camera, frame.pixels, f"a frame from {camera.frames}", frame.bit_depth))
            else:
                images.append(_rgb8(camera, paths[index], "capture"))
        self._sequence += 1
        return RigCapture(tuple(images), time.monotonic(), self._sequence - 1)


def _captures(camera: RigCamera) -> list[Path]:
    folder = Path(str(camera.frames))
    if camera.background is not None and not camera.background.is_file():
        raise StationError(
            f"rig camera {camera.name!r}: its background plate {camera.background} does not exist"
        )
    if not folder.is_dir():
        raise StationError(f"rig camera {camera.name!r}: its frames folder {folder} does not exist")
    background = camera.background.resolve() if camera.background is not None else None
    paths = sorted(
        p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.resolve() != background
    )
    if not paths:
        raise StationError(f"rig camera {camera.name!r}: no images in its frames folder {folder}")
    return paths


def _rgb8(camera: RigCamera, path: Path, what: str) -> np.ndarray:
    return _fit(camera, read_image(path), f"{what} {path}")


def _fit(camera: RigCamera, pixels: np.ndarray, what: str, bit_depth: int = 16) -> np.ndarray:
    """8-bit RGB of the camera's calibrated size, or one sentence naming both sizes."""
    k = camera.intrinsics
    if pixels.shape[:2] != (k.height, k.width):
        raise StationError(
            f"rig camera {camera.name!r}: {what} is {pixels.shape[1]}×{pixels.shape[0]}, "
            f"not the camera's calibrated {k.width}×{k.height}"
        )
    if pixels.ndim != 3 or pixels.shape[2] < 3:
        raise StationError(f"rig camera {camera.name!r}: {what} is not an RGB image")
    if pixels.dtype == np.uint16:  # a 16-bit file, or a camera's codes of ``bit_depth`` bits
        pixels = (pixels >> max(bit_depth - 8, 0)).astype(np.uint8)
    if pixels.dtype != np.uint8:
        raise StationError(f"rig camera {camera.name!r}: {what} holds {pixels.dtype} pixels, not 8-bit codes")
    return np.ascontiguousarray(pixels[..., :3])
