"""Wall outputs: where relit frames go, chosen by URI (``files:DIR``, ``null:``).

- ``files:DIR`` writes ``frame_NNNNNN.png`` (tone-mapped 8-bit sRGB) and, unless
  ``?exr=0``, ``frame_NNNNNN.exr`` (linear float32), each written whole or not at all.
- ``null:`` accepts frames and discards them, for benchmarks.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from urllib.parse import parse_qsl

import numpy as np

from station.errors import StationError
from station.imageio import write_image
from station.stages.relight import RelitFrame

__all__ = ["WALLS", "FilesWall", "NullWall", "Wall", "open_wall"]


class Wall(ABC):
    """A sink for relit frames; ``show`` gets the linear frame and its tone-mapped codes."""

    @abstractmethod
    def show(self, frame: RelitFrame, srgb8: np.ndarray) -> None:
        """Put one frame on the wall."""

    def close(self) -> None:  # noqa: B027 - most walls hold nothing to release
        """Flush and finish the output."""


class NullWall(Wall):
    def __init__(self, target: str, options: dict[str, str]) -> None:
        if target or options:
            raise StationError("the null: wall takes no folder or options")
        self.frames = 0

    def show(self, frame: RelitFrame, srgb8: np.ndarray) -> None:
        self.frames += 1


class FilesWall(Wall):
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
        self.exr = options.get("exr", "1") not in ("0", "false", "no")
        self.written: list[Path] = []

    def show(self, frame: RelitFrame, srgb8: np.ndarray) -> None:
        stem = self.folder / f"frame_{frame.sequence:06d}"
        write_image(stem.with_suffix(".png"), srgb8)
        if self.exr:
            write_image(stem.with_suffix(".exr"), frame.linear_rgb)
        self.written.append(stem.with_suffix(".png"))


WALLS: dict[str, Callable[[str, dict[str, str]], Wall]] = {"files": FilesWall, "null": NullWall}


def open_wall(text: str) -> Wall:
    """The wall for a URI such as ``files:out/frames`` or ``null:``."""
    scheme, sep, rest = text.partition(":")
    if not sep or scheme not in WALLS:
        known = ", ".join(f"{name}:" for name in WALLS)
        raise StationError(f"wall {text!r} is not one of {known}")
    target, _, query = rest.partition("?")
    try:
        options = dict(parse_qsl(query, strict_parsing=bool(query)))
    except ValueError:
        raise StationError(f"wall {text!r} has a malformed query {query!r}") from None
    return WALLS[scheme](target.removeprefix("//"), options)
