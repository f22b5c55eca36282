"""``video:FILE.mp4?fps=30``: the tone-mapped frames as a video that browsers play.

``.mp4`` and ``.mkv`` are H.264 (yuv420p, the profile every browser decodes) through PyAV's
FFmpeg (libx264 where it has it), with the moov atom at the front so a browser starts playing
before the whole file has loaded. Without PyAV or an H.264 encoder in it, OpenCV writes H.264
(``avc1``) where its build can (checked when the wall opens), and failing that MPEG-4 Part 2
(``mp4v``), which players such as VLC take but browsers do not: a warning says so, once.
``.avi`` is Motion JPEG through OpenCV.

The file is written to a temporary name beside the target and renamed on close, once the
encoder is flushed and the container finalised, so an interrupted run (SIGTERM: the loop
closes its walls) leaves a complete, playable video, and a crash leaves none. A write that
fails (a full disk) removes the temporary file and raises
:class:`~station.core.atomic.WriteError`, which stops the run (exit code 1): nothing
unplayable is renamed into place.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
from pathlib import Path

import numpy as np

from station.core.atomic import WriteError
from station.core.errors import StationError
from station.walls.base import Wall, WallFrame
from station.walls.video_writers import OpenCvWriter, PyAvWriter, VideoWriter, h264_encoder, opencv_writes

__all__ = ["VideoWall", "choose_writer"]

log = logging.getLogger(__name__)

SUFFIXES = (".mp4", ".mkv", ".avi")
_warned_fallback = False


def choose_writer(suffix: str) -> tuple[str, str]:
    """The (backend, codec) a file of this suffix is written with: ``("pyav", "libx264")``,
    ``("opencv", "avc1")``, or the fallbacks ``("opencv", "mp4v")`` and, for ``.avi``, MJPG."""
    global _warned_fallback
    if suffix == ".avi":
        return "opencv", "MJPG"
    encoder = h264_encoder()
    if encoder is not None:
        return "pyav", encoder
    if opencv_writes("avc1", suffix):
        return "opencv", "avc1"
    if not _warned_fallback:
        _warned_fallback = True
        log.warning(
            "video: neither this PyAV's FFmpeg (libx264) nor OpenCV has an H.264 encoder here, so %s "
            "files are MPEG-4 Part 2 (mp4v), which browsers will not play",
            suffix,
        )
    return "opencv", "mp4v"


class VideoWall(Wall):
    queue_size = 4
    records_every_frame = True

    def __init__(self, target: str, *, fps: float = 30.0) -> None:
        path = Path(target)
        if path.suffix.lower() not in SUFFIXES:
            raise StationError(f"the video: wall writes {', '.join(SUFFIXES)} files, not {target!r}")
        if not (math.isfinite(fps) and fps > 0):
            raise StationError(f"video fps {fps} must be positive")
        self.fps = fps
        if not path.parent.is_dir():
            raise StationError(f"the folder of video file {path} does not exist")
        self.path = path
        self.name = f"video:{path}"
        self.backend, self.codec = choose_writer(path.suffix.lower())
        self._partial = path.with_name(f".{path.stem}.partial{path.suffix}")
        self._writer: VideoWriter | None = None
        self.frames = 0

    def show(self, frame: WallFrame) -> None:
        try:
            if self._writer is None:
                self._writer = self._open(*frame.srgb8.shape[:2])
            self._writer.write(np.ascontiguousarray(frame.srgb8))
        except OSError as error:
            failure = self._failure(error)  # before the file goes: the free space is the disk's state
            self._abandon()
            raise failure from None
        self.frames += 1

    def _open(self, height: int, width: int) -> VideoWriter:
        if self.backend == "pyav":
            return PyAvWriter(self._partial, self.codec, self.fps, width, height)
        return OpenCvWriter(self._partial, self.codec, self.fps, width, height)

    def close(self) -> None:
        """Finish the file and rename it into place; a failure removes it and raises WriteError."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
            os.replace(self._partial, self.path)
        except OSError as error:
            failure = self._failure(error)
            self._partial.unlink(missing_ok=True)
            raise failure from None

    def _abandon(self) -> None:
        """Drop the half-written file after a failed write (its encoder may fail again closing)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            with contextlib.suppress(OSError):
                writer.close()
        self._partial.unlink(missing_ok=True)

    def _failure(self, error: OSError) -> WriteError:
        return WriteError.of("video", self.path, error.strerror or str(error), self._partial)
