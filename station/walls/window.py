"""``window:`` (``window:?display=1&fullscreen=0``): the tone-mapped frames in a window, fullscreen
on a projector by default, through pygame (the optional ``window`` extra).

The window lives in the wall's own thread, which is the only one that touches SDL. Closing
the window or pressing Escape does not stop the loop; SIGINT does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from station.core.errors import StationError
from station.walls.base import Wall, WallFrame

if TYPE_CHECKING:
    import pygame

__all__ = ["WindowWall"]


class WindowWall(Wall):
    def __init__(self, target: str, *, display: int = 0, fullscreen: bool = True) -> None:
        try:
            import pygame
        except ImportError:
            raise StationError(
                "the window: wall needs pygame; install it with pip install 'station[window]'"
            ) from None
        if target:
            raise StationError("the window: wall takes only ?display=N&fullscreen=0|1")
        if display < 0:
            raise StationError(f"window display {display} must not be negative")
        self.pygame = pygame
        self.display = display
        self.fullscreen = fullscreen
        self.name = f"window:{self.display}"
        self._screen: pygame.Surface | None = None
        self.frames = 0

    def _open(self, width: int, height: int) -> pygame.Surface:
        pg = self.pygame
        pg.display.init()
        flags = pg.FULLSCREEN if self.fullscreen else 0
        size = (0, 0) if self.fullscreen else (width, height)
        try:
            return pg.display.set_mode(size, flags, display=self.display)
        except pg.error as error:
            raise StationError(f"cannot open a window on display {self.display}: {error}") from None

    def show(self, frame: WallFrame) -> None:
        pg = self.pygame
        height, width = frame.srgb8.shape[:2]
        screen = self._screen
        if screen is None:
            screen = self._screen = self._open(width, height)
        for event in pg.event.get():  # keeps the window responsive; quitting is left to SIGINT
            if event.type == pg.KEYDOWN and event.key == pg.K_ESCAPE:
                pg.display.iconify()
        picture = pg.image.frombuffer(frame.srgb8.tobytes(), (width, height), "RGB")
        screen_w, screen_h = screen.get_size()
        scale = min(screen_w / width, screen_h / height)
        size = (round(width * scale), round(height * scale))
        screen.fill((0, 0, 0))
        screen.blit(
            pg.transform.smoothscale(picture, size), ((screen_w - size[0]) // 2, (screen_h - size[1]) // 2)
        )
        pg.display.flip()
        self.frames += 1

    def close(self) -> None:
        if self._screen is not None:
            self.pygame.display.quit()
            self._screen = None
