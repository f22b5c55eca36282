"""``files:DIR``: a PNG (tone-mapped 8-bit sRGB) and, unless ``?exr=0``, a linear float32
EXR per frame, ``frame_NNNNNN``, each written whole or not at all (OpenImageIO).

Files are written by a small pool of threads (OpenImageIO lets go of the GIL while it
encodes), up to ``IN_FLIGHT`` frames at once: a frame's PNG and EXR took 17.7 ms one after
the other here, 11.7 ms side by side, and the loop then keeps both cores busy. ``show``
returns once the frame is handed to the pool; ``close`` waits for every file, and the
first write that failed (:class:`~station.core.atomic.WriteError`: a full disk) is raised
by the next ``show`` or by ``close``, which ends the run. A failed file leaves nothing under
its name.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from station.core.errors import StationError
from station.core.imageio import write_image
from station.walls.base import Wall, WallFrame

__all__ = ["FilesWall"]

IN_FLIGHT = 3
"""Frames being written at once; more only queue up for the same two cores."""


class FilesWall(Wall):
    records_every_frame = True

    def __init__(self, target: str, *, exr: bool = True) -> None:
        if not target:
            raise StationError("the files: wall needs a folder, as in files:out/frames")
        self.folder = Path(target)
        if self.folder.exists() and not self.folder.is_dir():
            raise StationError(f"wall folder {self.folder} exists and is not a folder")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.name = f"files:{self.folder}"
        self.exr = self.wants_linear = exr
        self._pool = ThreadPoolExecutor(2 * IN_FLIGHT, thread_name_prefix="files-wall")
        self._writing: deque[Future] = deque()
        self.written = 0

    def show(self, frame: WallFrame) -> None:
        limit = (2 if self.exr else 1) * IN_FLIGHT
        while self._writing and (self._writing[0].done() or len(self._writing) >= limit):
            self._writing.popleft().result()  # raises the write's failure
        stem = self.folder / f"frame_{frame.index:06d}"
        self._writing.append(self._pool.submit(write_image, stem.with_suffix(".png"), frame.srgb8))
        if self.exr:
            linear = frame.linear_rgb
            if linear is None:
                raise StationError(f"{self.name} was given a frame without its linear radiance")
            self._writing.append(self._pool.submit(write_image, stem.with_suffix(".exr"), linear))
        self.written += 1

    def close(self) -> None:
        try:
            while self._writing:
                self._writing.popleft().result()
        finally:
            self._pool.shutdown()
