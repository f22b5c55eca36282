"""The web wall's pictures: made and JPEG-encoded only when a client asks, once per version.

The loop's threads :meth:`Picture.set` a source (a frame, a lighting) with how to render it;
the server loop awaits :meth:`Picture.jpeg`, which starts one encode per version in a thread
pool and lets every client that asks meanwhile await the same one, so fifty viewers cost one
encode per frame and the server loop never waits on OpenCV.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

import cv2
import numpy as np

__all__ = ["JPEG_QUALITY", "Picture", "SharedRender", "encode_jpeg"]

JPEG_QUALITY = 85


def encode_jpeg(rgb: np.ndarray, quality: int = JPEG_QUALITY) -> bytes | None:
    """JFIF bytes of an 8-bit RGB image (None if OpenCV refuses it)."""
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    return data.tobytes() if ok else None


class Picture:
    """An image made on demand from a source that changes now and then."""

    def __init__(self) -> None:
        self.version = -1
        self._source: object = None
        self._render: Callable[[Any], np.ndarray] | None = None
        self._lock = threading.Lock()  # set() runs in the loop's threads, jpeg() on the server loop
        self._encoding: tuple[int, asyncio.Future[bytes | None]] | None = None

    def set(self, version: int, source: object, render: Callable[[Any], np.ndarray]) -> None:
        """The newest source and its renderer (called from any thread; costs a reference)."""
        with self._lock:
            self.version, self._source, self._render = version, source, render

    async def jpeg(self, pool: Executor) -> tuple[int, bytes] | None:
        """The newest version's JPEG, with its version (None while there is nothing to show)."""
        with self._lock:
            version, source, render = self.version, self._source, self._render
        if source is None or render is None:
            return None
        if self._encoding is None or self._encoding[0] != version:
            encoding = asyncio.get_running_loop().run_in_executor(pool, _render_jpeg, render, source)
            self._encoding = (version, encoding)
        encoded_version, encoding = self._encoding
        data = await asyncio.shield(encoding)  # one viewer leaving must not cancel the others' encode
        return None if data is None else (encoded_version, data)


def _render_jpeg(render: Callable[[Any], np.ndarray], source: object) -> bytes | None:
    return encode_jpeg(render(source))


class SharedRender:
    """A render whose one result several pictures share (the faces, at one exposure): the first
    caller computes it, the others wait for it."""

    def __init__(self, render: Callable[[Any], dict[str, np.ndarray]]) -> None:
        self._render = render
        self._result: dict[str, np.ndarray] | None = None
        self._lock = threading.Lock()

    def __call__(self, source: object) -> dict[str, np.ndarray]:
        with self._lock:
            if self._result is None:
                self._result = self._render(source)
            return self._result

    def part(self, name: str) -> Callable[[Any], np.ndarray]:
        """The render of one picture: its entry of the shared result."""
        return lambda source: self(source)[name]
