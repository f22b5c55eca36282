"""``null:``: accepts frames and discards them, for benchmarks."""

from __future__ import annotations

from station.core.errors import StationError
from station.walls.base import Wall, WallFrame

__all__ = ["NullWall"]


class NullWall(Wall):
    name = "null:"

    def __init__(self, target: str) -> None:
        if target:
            raise StationError("the null: wall takes no folder or options")
        self.frames = 0

    def show(self, frame: WallFrame) -> None:
        self.frames += 1
