"""``faces:DIR?walls=…&size=512``: the Site A environment as tone-mapped faces for Site B's
surround projectors, one PNG per wall (``DIR/NAME.png``), rewritten whenever the lighting
changes; the six cube faces unless ``walls`` names a site's own (``name:yaw,pitch[,fov]``
in degrees, ``;`` between walls; see :mod:`station.walls.probe_view`).

The faces are rendered in this wall's thread when the next frame arrives after a new
lighting, so the lighting thread only hands over a reference.
"""

from __future__ import annotations

from pathlib import Path

from station.core.errors import StationError
from station.core.imageio import write_image
from station.core.products import Lighting
from station.walls.base import Wall, WallFrame
from station.walls.probe_view import CUBE_FACES, environment_faces, parse_wall_directions

__all__ = ["FacesWall"]


class FacesWall(Wall):
    def __init__(self, target: str, *, walls: str | None = None, size: int = 512) -> None:
        if not target:
            raise StationError("the faces: wall needs a folder, as in faces:out/faces")
        if not 8 <= size <= 8192:
            raise StationError(f"faces size {size} must be a whole number of pixels from 8 to 8192")
        self.size = size
        self.walls = parse_wall_directions(walls) if walls is not None else CUBE_FACES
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
