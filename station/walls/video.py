"""``video:FILE.mp4?fps=30``: the tone-mapped frames as a video, through OpenCV's VideoWriter.

The file is written to a temporary name beside the target and renamed on close, once the
writer has finalised it, so an interrupted run leaves a playable video or none.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2

from station.core.errors import StationError
from station.walls.base import Wall, WallFrame

__all__ = ["VideoWall"]

CODECS = {".mp4": "mp4v", ".avi": "MJPG", ".mkv": "mp4v"}


class VideoWall(Wall):
    queue_size = 4
    records_every_frame = True

    def __init__(self, target: str, *, fps: float = 30.0) -> None:
        path = Path(target)
        if path.suffix.lower() not in CODECS:
            raise StationError(f"the video: wall writes {', '.join(CODECS)} files, not {target!r}")
        if not (math.isfinite(fps) and fps > 0):
            raise StationError(f"video fps {fps} must be positive")
        self.fps = fps
        if not path.parent.is_dir():
            raise StationError(f"the folder of video file {path} does not exist")
        self.path = path
        self.name = f"video:{path}"
        self._partial = path.with_name(f".{path.stem}.partial{path.suffix}")
        self._writer: cv2.VideoWriter | None = None
        self.frames = 0

    def show(self, frame: WallFrame) -> None:
        height, width = frame.srgb8.shape[:2]
        if self._writer is None:
            fourcc = cv2.VideoWriter.fourcc(*CODECS[self.path.suffix.lower()])
            self._writer = cv2.VideoWriter(str(self._partial), fourcc, self.fps, (width, height))
            if not self._writer.isOpened():
                raise StationError(f"OpenCV cannot write video {self.path}")
        self._writer.write(cv2.cvtColor(frame.srgb8, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            os.replace(self._partial, self.path)
