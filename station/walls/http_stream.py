"""The web wall's MJPEG viewers: each frame is written once to every viewer ready for it, and
skipped for a viewer that is not.

A viewer is ready when its socket has taken the frame before (nothing of it waits in the
transport's buffer), so a lagging viewer skips frames and nothing is ever queued for it: at
most one frame waits in user space, and the send buffer every connection of the wall has
(:data:`station.walls.http_guard.SEND_BUFFER_BYTES`) in the kernel. A viewer
that has taken nothing for ``timeout_s`` is dropped. One pass over the viewers writes a frame
to all of them, so the server's thread holds Python's lock for a few microseconds a viewer
rather than a coroutine's turn each, and the live loop in the same process hardly waits for it.
"""

from __future__ import annotations

import asyncio
import logging

from station.walls.http_guard import drop

__all__ = ["Viewer", "Viewers", "stream_part"]

logger = logging.getLogger(__name__)


def stream_part(jpeg: bytes, boundary: str) -> bytes:
    """One frame's part of a ``multipart/x-mixed-replace`` stream."""
    head = f"--{boundary}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
    return head.encode() + jpeg + b"\r\n"


class Viewer:
    """One MJPEG viewer: its transport, whether its response is chunked (HTTP/1.1), the frame it
    was last sent and when, and ``done``, set when it is dropped or the wall closes."""

    def __init__(self, transport: asyncio.Transport, now_s: float) -> None:
        self.transport = transport
        self.chunked: bool | None = None  # None until the response's head is sent
        self.shown = -1
        self.taken_s = now_s
        self.done: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def end(self) -> None:
        if not self.done.done():
            self.done.set_result(None)


class Viewers:
    """The wall's viewers, at most ``limit``, each dropped after ``timeout_s`` without taking a
    frame; used on the server's event loop only."""

    def __init__(self, limit: int, timeout_s: float, boundary: str) -> None:
        self.limit, self.timeout_s, self.boundary = limit, timeout_s, boundary
        self.all: set[Viewer] = set()
        self._parts: tuple[int, bytes, bytes] = (-1, b"", b"")

    def full(self) -> bool:
        return len(self.all) >= self.limit

    def join(self, transport: asyncio.Transport, now_s: float) -> Viewer:
        viewer = Viewer(transport, now_s)
        self.all.add(viewer)
        return viewer

    def leave(self, viewer: Viewer) -> None:
        viewer.end()
        self.all.discard(viewer)

    def end_all(self) -> None:
        for viewer in self.all:
            viewer.end()

    def offer(self, version: int, jpeg: bytes, now_s: float) -> None:
        """Frame ``version`` to every viewer that has not had it and has taken the one before;
        a viewer that has taken nothing for :attr:`timeout_s` is dropped instead."""
        plain, chunked = self._framed(version, jpeg)
        for viewer in list(self.all):
            if viewer.chunked is None or viewer.shown >= version:
                continue
            transport = viewer.transport
            if transport.is_closing():
                viewer.end()
            elif transport.get_write_buffer_size() == 0:
                transport.write(chunked if viewer.chunked else plain)
                viewer.shown, viewer.taken_s = version, now_s
            elif now_s - viewer.taken_s > self.timeout_s:
                logger.info("the web wall dropped a viewer that took no frame for %g s", self.timeout_s)
                drop(transport)
                viewer.end()

    def _framed(self, version: int, jpeg: bytes) -> tuple[bytes, bytes]:
        """The frame's part as it is, for HTTP/1.0, and as one HTTP/1.1 chunk, made once a frame."""
        if self._parts[0] != version:
            part = stream_part(jpeg, self.boundary)
            self._parts = (version, part, b"%x\r\n%b\r\n" % (len(part), part))
        return self._parts[1], self._parts[2]
