"""``files://DIR``: a folder of bracket images of one static view, served as a one-bracket camera.

Images (PNG, TIFF, JPEG) are read through OpenImageIO in file-name order. Exposure
times come from ``times.txt`` or ``shutter_times.txt`` in the folder (one per line, in
file-name order; ``0.004`` or ``1/250``), or else from each image's EXIF ExposureTime.

RAW files (DNG, CR2, NEF, ARW, RAF, ORF, RW2) are decoded by rawpy (LibRaw) into linear
16-bit RGB with ``postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
adjust_maximum_thr=0, use_camera_wb=True, user_flip=0)``: LibRaw subtracts the black
level and scales the white level to 65535, the camera's white balance puts the channels
on one scale, and ``adjust_maximum_thr=0`` keeps LibRaw from rescaling each frame by its
own brightest pixels (which broke linearity between exposures, DESIGN.md). Such frames
need no response curve: merge them with ``--calib linear``. RAW brackets take their
times from the times file.
"""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from station.core.errors import EndOfStream, StationError
from station.core.frames import Bracket, Frame, parse_seconds
from station.core.imageio import read_image
from station.drivers.camera import Camera

__all__ = ["FilesCamera", "read_raw", "read_times_file"]

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg")
RAW_SUFFIXES = (".dng", ".cr2", ".nef", ".arw", ".raf", ".orf", ".rw2")
TIMES_FILES = ("times.txt", "shutter_times.txt")


def read_times_file(path: Path) -> list[float]:
    """Exposure times in seconds, one per non-empty line; fractions like ``1/1024`` allowed."""
    times = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            times.append(parse_seconds(text))
        except StationError as exc:
            raise StationError(f"{path} line {number}: {exc}") from None
    steps = [b - a for a, b in itertools.pairwise(times)]
    if any(step == 0 for step in steps):
        raise StationError(f"{path} lists the same exposure time twice")
    if not (all(step > 0 for step in steps) or all(step < 0 for step in steps)):
        raise StationError(f"{path}: exposure times must run in one direction in file-name order")
    return times


def read_raw(path: Path) -> np.ndarray:
    """Linear 16-bit RGB from a RAW file (see the module docstring for the decode settings)."""
    import rawpy

    try:
        with rawpy.imread(str(path)) as raw:
            return raw.postprocess(
                gamma=(1, 1),
                no_auto_bright=True,
                output_bps=16,
                adjust_maximum_thr=0,
                use_camera_wb=True,
                user_flip=0,
            )
    except (rawpy.LibRawError, OSError) as exc:
        raise StationError(f"cannot decode RAW file {path}: {exc}") from None


class FilesCamera(Camera):
    """A folder of images as a camera that yields its one bracket, then ends."""

    def __init__(self, folder: str) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise StationError(f"files://{folder}: folder {self.folder} does not exist")
        suffixes = IMAGE_SUFFIXES + RAW_SUFFIXES
        self.paths = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in suffixes)
        if not self.paths:
            raise StationError(f"files://{folder}: no PNG, TIFF, JPEG or RAW images in {self.folder}")
        self.times_s = self._exposure_times()
        self.source_id = f"files:{self.folder.name}"
        self._served = False

    def _exposure_times(self) -> list[float]:
        for name in TIMES_FILES:
            path = self.folder / name
            if path.is_file():
                times = read_times_file(path)
                if len(times) != len(self.paths):
                    raise StationError(
                        f"{path} gives {len(times)} exposure times for {len(self.paths)} images"
                    )
                return times
        if any(p.suffix.lower() in RAW_SUFFIXES for p in self.paths):
            raise StationError(f"files://{self.folder} holds RAW files; give their times in times.txt")
        times = []
        for path in self.paths:
            image = oiio.ImageInput.open(str(path))
            seconds = image.spec().getattribute("ExposureTime") if image is not None else None
            if image is not None:
                image.close()
            if not seconds:
                raise StationError(
                    f"files://{self.folder}: {path.name} has no EXIF ExposureTime and there is no times.txt"
                )
            times.append(float(seconds))
        return times

    def default_exposures(self) -> tuple[float, ...]:
        return tuple(sorted(self.times_s))

    def set_exposure(self, seconds: float) -> float:
        if not any(math.isclose(seconds, t, rel_tol=1e-6) for t in self.times_s):
            raise StationError(f"files://{self.folder} has no image at {seconds:.6g} s")
        return seconds

    def grab(self) -> Frame:
        raise StationError(f"files://{self.folder} serves whole brackets only")

    def capture_bracket(self, exposures_s=None) -> Bracket:
        """The folder's bracket (once; then :class:`EndOfStream`), or its subset at ``exposures_s``."""
        if self._served:
            raise EndOfStream
        wanted = self.times_s if exposures_s is None else [self.set_exposure(t) for t in exposures_s]
        frames = []
        for sequence, (path, seconds) in enumerate(zip(self.paths, self.times_s, strict=True)):
            if not any(math.isclose(seconds, w, rel_tol=1e-6) for w in wanted):
                continue
            pixels = read_raw(path) if path.suffix.lower() in RAW_SUFFIXES else read_image(path)[..., :3]
            if pixels.dtype not in (np.uint8, np.uint16):
                raise StationError(f"{path} holds {pixels.dtype} pixels, not 8- or 16-bit codes")
            if pixels.shape[2] != 3:
                raise StationError(f"{path} has {pixels.shape[2]} channels, not RGB")
            frames.append(
                Frame(
                    pixels=pixels,
                    bit_depth=8 * pixels.dtype.itemsize,
                    exposure_s=seconds,
                    gain=1.0,
                    timestamp_s=time.monotonic(),
                    sequence=sequence,
                    source_id=self.source_id,
                )
            )
        self._served = True
        return Bracket.of(frames)
