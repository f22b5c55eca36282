"""``faces:DIR?walls=…&size=512``: the Site A environment as tone-mapped faces for Site B's
surround projectors, one PNG per wall (``DIR/NAME.png``), rewritten whenever the lighting
changes; the six cube faces unless ``walls`` names a site's own (``name:yaw,pitch[,fov]``
in degrees, ``;`` between walls; see :mod:`station.walls.probe_view`).

The faces are rendered in this wall's thread when the next frame arrives after a new
lighting, so the lighting thread only hands over a reference.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from station.core.errors import StationError
from station.core.imageio import write_image
from station.walls.base import Wall, WallFrame
from station.walls.probe_view import CUBE_FACES, environment_faces, parse_wall_directions

if TYPE_CHECKING:
    from station.loop.pipeline import Lighting

__all__ = ["FacesWall"]


class FacesWall(Wall):
    def __init__(self, target: str, options: dict[str, str]) -> None:
        if not target:
            raise StationError("the faces: wall needs a folder, as in faces:out/faces")
        unknown = set(options) - {"walls", "size"}
        if unknown:
            raise StationError(f"the faces: wall has no option {sorted(unknown)[0]!r}; it takes walls, size")
        size = options.get("size", "512")
        if not size.isdigit() or not 8 <= int(size) <= 8192:
            raise StationError(f"faces size {size!r} must be a whole number of pixels from 8 to 8192")
        self.size = int(size)
        self.walls = parse_wall_directions(options["walls"]) if "walls" in options else CUBE_FACES
        self.folder = Path(target)
        if self.folder.exists() and not self.folder.is_dir():
            raise StationError(f"faces folder {self.folder} exists and is not a folder")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.name = f"faces:{self.folder}"
        self._pending: Lighting | None = None
        self.updates = 0

    def lighting(self, lighting: Lighting) -> None:
        self._pending = lighting

    def show(self, frame: WallFrame) -> None:
        lighting, self._pending = self._pending, None
        if lighting is None:
            return
        for name, face in environment_faces(lighting.env.radiance, self.walls, self.size).items():
            write_image(self.folder / f"{name}.png", face)
        self.updates += 1
