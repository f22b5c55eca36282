"""``files:DIR``: a PNG (tone-mapped 8-bit sRGB) and, unless ``?exr=0``, a linear float32
EXR per frame, ``frame_NNNNNN``, each written whole or not at all (OpenImageIO).

The two files of a frame are written at once, in two threads (OpenImageIO lets go of the
GIL while it encodes): 11.7 ms a frame against 17.7 ms one after the other here.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from station.errors import StationError
from station.imageio import write_image
from station.walls.base import Wall, WallFrame

__all__ = ["FilesWall"]


class FilesWall(Wall):
    records_every_frame = True

    def __init__(self, target: str, options: dict[str, str]) -> None:
        if not target:
            raise StationError("the files: wall needs a folder, as in files:out/frames")
        unknown = set(options) - {"exr"}
        if unknown:
            raise StationError(f"the files: wall has no option {sorted(unknown)[0]!r}; it takes exr")
        self.folder = Path(target)
        if self.folder.exists() and not self.folder.is_dir():
            raise StationError(f"wall folder {self.folder} exists and is not a folder")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.name = f"files:{self.folder}"
        self.exr = options.get("exr", "1") not in ("0", "false", "no")
        self._exr_writer = ThreadPoolExecutor(1, thread_name_prefix="exr") if self.exr else None
        self.written = 0

    def show(self, frame: WallFrame) -> None:
        stem = self.folder / f"frame_{frame.index:06d}"
        exr = None
        if self._exr_writer is not None:
            exr = self._exr_writer.submit(write_image, stem.with_suffix(".exr"), frame.linear_rgb)
        write_image(stem.with_suffix(".png"), frame.srgb8)
        if exr is not None:
            exr.result()
        self.written += 1

    def close(self) -> None:
        if self._exr_writer is not None:
            self._exr_writer.shutdown()
