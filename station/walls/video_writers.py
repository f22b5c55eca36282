"""The encoders behind the ``video:`` wall: PyAV (FFmpeg's libraries, H.264 through libx264) and
OpenCV's VideoWriter, each taking 8-bit RGB frames and finishing the file on ``close``, and
the checks of what this machine's builds can write.

A write that fails raises OSError (:class:`~station.core.atomic.WriteError`, or the one PyAV
raises, e.g. ENOSPC): FFmpeg reports its errors through PyAV, but OpenCV's writer reports none,
so :class:`OpenCvWriter` checks on ``close`` that the file it finished plays to its last frame."""

from __future__ import annotations

import functools
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from station.core.atomic import WriteError
from station.core.errors import StationError

__all__ = [
    "H264_ENCODERS",
    "OpenCvWriter",
    "PyAvWriter",
    "VideoWriter",
    "h264_encoder",
    "opencv_writes",
    "plays_to_the_end",
]

H264_ENCODERS = ("libx264", "libopenh264")
"""Software H.264 encoders, best first (FFmpeg's plain ``h264`` may name a hardware one)."""
X264_OPTIONS: dict[str, object] = {"crf": "20", "preset": "veryfast"}
"""Visually clean frames at a speed a wall thread keeps up with (about 4 ms a 512² frame here)."""


class VideoWriter(Protocol):
    def write(self, rgb: np.ndarray) -> None: ...

    def close(self) -> None: ...


@functools.cache
def h264_encoder() -> str | None:
    """The first of :data:`H264_ENCODERS` that PyAV's FFmpeg has (None without PyAV or one)."""
    try:
        import av
    except ImportError:
        return None
    for name in H264_ENCODERS:
        try:
            av.codec.Codec(name, "w")
        except av.codec.codec.UnknownCodecError:
            continue
        return name
    return None


@functools.cache
def opencv_writes(fourcc: str, suffix: str) -> bool:
    """Whether OpenCV's build here writes ``fourcc`` into a ``suffix`` file (tried on a tiny one)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"probe{suffix}"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), 10.0, (16, 16))
        if not writer.isOpened():
            return False
        writer.write(np.zeros((16, 16, 3), np.uint8))
        writer.release()
        return path.is_file() and path.stat().st_size > 0


class PyAvWriter:
    """H.264 (yuv420p) through PyAV; odd sizes are padded by one edge row or column, since
    4:2:0 chroma needs even ones."""

    def __init__(self, path: Path, codec: str, fps: float, width: int, height: int) -> None:
        import av

        self.rate = Fraction(fps).limit_denominator(1001)
        options = {"movflags": "+faststart"} if path.suffix.lower() == ".mp4" else {}
        try:
            self._container = av.open(str(path), mode="w", container_options=options)
            stream = self._container.add_stream(codec, rate=self.rate)
        except av.error.FFmpegError as error:
            raise StationError(f"PyAV cannot write video {path}: {error}") from None
        assert isinstance(stream, av.VideoStream)
        self._stream = stream
        self._stream.width, self._stream.height = width + width % 2, height + height % 2
        self._stream.pix_fmt = "yuv420p"
        if codec == "libx264":
            self._stream.options = dict(X264_OPTIONS)
        self._frames = 0

    def write(self, rgb: np.ndarray) -> None:
        import av

        height, width = rgb.shape[:2]
        if width % 2 or height % 2:
            rgb = np.pad(rgb, ((0, height % 2), (0, width % 2), (0, 0)), mode="edge")
        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        frame.pts, frame.time_base = self._frames, 1 / self.rate
        self._frames += 1
        with _ffmpeg_errors():
            self._container.mux(self._stream.encode(frame))

    def close(self) -> None:
        """Flush the encoder's delayed frames and write the container's index."""
        with _ffmpeg_errors():
            try:
                self._container.mux(self._stream.encode(None))
            finally:
                self._container.close()


@contextmanager
def _ffmpeg_errors() -> Iterator[None]:
    """FFmpeg's failures (a full disk, an I/O error) as OSError, with FFmpeg's reason."""
    import av

    try:
        yield
    except av.error.FFmpegError as error:
        raise WriteError(error.strerror or str(error)) from None


class OpenCvWriter:
    """cv2.VideoWriter with ``fourcc`` (avc1, mp4v, MJPG)."""

    def __init__(self, path: Path, fourcc: str, fps: float, width: int, height: int) -> None:
        self.path = path
        self._writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), fps, (width, height))
        if not self._writer.isOpened():
            raise StationError(f"OpenCV cannot write {fourcc} video {path}")
        self._frames = 0

    def write(self, rgb: np.ndarray) -> None:
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self._frames += 1

    def close(self) -> None:
        """Finish the file and check it, since OpenCV's writer says nothing of a failed write."""
        self._writer.release()
        if self._frames and not plays_to_the_end(self.path, self._frames):
            raise WriteError(f"the finished file does not play its {self._frames} frames")


def plays_to_the_end(path: Path, frames: int) -> bool:
    """Whether the video at ``path`` holds ``frames`` frames and its last one decodes (a file
    cut short by a full disk loses its index, or its last frames)."""
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened() or int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) != frames:
            return False
        capture.set(cv2.CAP_PROP_POS_FRAMES, frames - 1)
        return bool(capture.read()[0])
    finally:
        capture.release()
