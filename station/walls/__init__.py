"""Wall outputs: where relit frames go, chosen by URI; several may run at once.

- ``files:DIR`` — PNG plus linear EXR per frame (:mod:`station.walls.files`);
- ``null:`` — discards frames, for benchmarks;
- ``video:FILE.mp4`` — H.264 that browsers play, through PyAV (:mod:`station.walls.video`);
- ``http://127.0.0.1:PORT`` — a live web page for Site B, served by aiohttp (:mod:`station.walls.http`);
- ``window:`` — a fullscreen projector window through pygame (:mod:`station.walls.window`);
- ``faces:DIR`` — the environment as faces for surround projectors (:mod:`station.walls.faces`).
"""

from __future__ import annotations

from collections.abc import Callable

from station.core.uri import keyword_arguments, parse_wall_uri
from station.walls.base import Wall, WallFrame
from station.walls.faces import FacesWall
from station.walls.files import FilesWall
from station.walls.http import HttpWall
from station.walls.null import NullWall
from station.walls.video import VideoWall
from station.walls.window import WindowWall

__all__ = ["WALLS", "Wall", "WallFrame", "open_wall"]


WALLS: dict[str, Callable[..., Wall]] = {
    "files": FilesWall,
    "null": NullWall,
    "video": VideoWall,
    "http": HttpWall,
    "window": WindowWall,
    "faces": FacesWall,
}


def open_wall(text: str) -> Wall:
    """The wall for a URI such as ``files:out/frames``, ``null:`` or ``http://127.0.0.1:8080``;
    its options are the keyword-only parameters of the wall's constructor."""
    uri = parse_wall_uri(text, WALLS)
    kind = WALLS[uri.scheme]
    return kind(uri.target, **keyword_arguments(uri, kind))
