"""Wall outputs: where relit frames go, chosen by URI; several may run at once.

- ``files:DIR`` — PNG plus linear EXR per frame (:mod:`station.walls.files`);
- ``null:`` — discards frames, for benchmarks;
- ``video:FILE.mp4`` — cv2.VideoWriter (:mod:`station.walls.video`);
- ``http://127.0.0.1:PORT`` — a live web page (:mod:`station.walls.http`);
- ``window:`` — a fullscreen projector window through pygame (:mod:`station.walls.window`);
- ``faces:DIR`` — the environment as faces for surround projectors (:mod:`station.walls.faces`).
"""

from __future__ import annotations

from collections.abc import Callable
from urllib.parse import parse_qsl

from station.core.errors import StationError
from station.walls.base import Wall, WallFrame
from station.walls.faces import FacesWall
from station.walls.files import FilesWall
from station.walls.http import HttpWall
from station.walls.null import NullWall
from station.walls.video import VideoWall
from station.walls.window import WindowWall

__all__ = ["WALLS", "Wall", "WallFrame", "open_wall"]


WALLS: dict[str, Callable[[str, dict[str, str]], Wall]] = {
    "files": FilesWall,
    "null": NullWall,
    "video": VideoWall,
    "http": HttpWall,
    "window": WindowWall,
    "faces": FacesWall,
}


def open_wall(text: str) -> Wall:
    """The wall for a URI such as ``files:out/frames``, ``null:`` or ``http://127.0.0.1:8080``."""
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
