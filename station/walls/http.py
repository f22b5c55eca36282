"""``http://HOST:PORT``: a small web wall. One page shows the relit frame live (MJPEG), the
unwrapped probe with its lights drawn on it, the environment faces and the live stats.

It binds to the URI's host, ``127.0.0.1`` unless told otherwise (``http://0.0.0.0:8080``
opens it to the network); port 0 takes any free port, and :attr:`HttpWall.url` says which.
Pictures are JPEG-encoded only when a client asks, once per frame or lighting, so a wall
nobody watches costs a reference per frame.

Routes: ``/`` the page, ``/stream.mjpg``, ``/frame.jpg``, ``/probe.jpg``,
``/faces/NAME.jpg``, ``/stats.json``.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.products import Lighting
from station.walls.base import Wall, WallFrame
from station.walls.probe_view import (
    CUBE_FACES,
    environment_faces,
    environment_with_lights,
    parse_wall_directions,
)

__all__ = ["HttpWall"]

JPEG_QUALITY = 85
BOUNDARY = "station-frame"


class _Picture:
    """An image made on demand from a source that changes now and then, encoded once per version."""

    def __init__(self) -> None:
        self.version = -1
        self._source: object = None
        self._render: Callable[[Any], np.ndarray] | None = None
        self._jpeg: tuple[int, bytes] | None = None
        self._lock = threading.Lock()

    def set(self, version: int, source: object, render) -> None:
        with self._lock:
            self.version, self._source, self._render = version, source, render

    def jpeg(self) -> tuple[int, bytes] | None:
        with self._lock:
            if self._source is None or self._render is None:
                return None
            if self._jpeg is None or self._jpeg[0] != self.version:
                rgb = self._render(self._source)
                ok, data = cv2.imencode(
                    ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
                )
                if not ok:
                    return None
                self._jpeg = (self.version, data.tobytes())
            return self._jpeg


class HttpWall(Wall):
    def __init__(self, target: str, *, walls: str | None = None) -> None:
        host, sep, port_text = target.rstrip("/").rpartition(":")
        if not sep or not port_text.isdigit():
            raise StationError(f"the http wall needs host:port, as in http://127.0.0.1:8080, not {target!r}")
        self.walls = parse_wall_directions(walls) if walls is not None else CUBE_FACES
        self.frame = _Picture()
        self.probe = _Picture()
        self.faces: dict[str, _Picture] = {w.name: _Picture() for w in self.walls}
        self._stats: dict = {}
        self._new_frame = threading.Condition()
        self._closed = False
        self._lighting_version = 0
        try:
            self.server = ThreadingHTTPServer((host or "127.0.0.1", int(port_text)), _handler(self))
        except OSError as error:
            raise StationError(f"the http wall cannot listen on {target}: {error.strerror}") from None
        self.server.daemon_threads = True
        bound_host, bound_port = self.server.server_address[:2]
        shown_host = bound_host.decode() if isinstance(bound_host, bytes) else bound_host
        self.url = f"http://{shown_host}:{bound_port}/"
        self.name = f"http:{self.url}"
        self._thread = threading.Thread(target=self.server.serve_forever, name="http-wall", daemon=True)
        self._thread.start()

    def show(self, frame: WallFrame) -> None:
        with self._new_frame:
            self.frame.set(frame.index, frame.srgb8, np.asarray)
            self._new_frame.notify_all()

    def lighting(self, lighting: Lighting) -> None:
        self._lighting_version += 1
        version = self._lighting_version
        self.probe.set(version, lighting, lambda x: environment_with_lights(x.env.radiance, x.lights))
        faces: dict[str, np.ndarray] = {}

        def face(name: str, radiance: np.ndarray) -> np.ndarray:
            if not faces:  # one exposure for all faces: they are rendered together
                faces.update(environment_faces(radiance, self.walls))
            return faces[name]

        for name, picture in self.faces.items():
            picture.set(version, lighting.env.radiance, lambda r, n=name: face(n, r))

    def stats(self, stats: dict) -> None:
        self._stats = {**stats, "lighting_version": self._lighting_version, "faces": list(self.faces)}

    def close(self) -> None:
        with self._new_frame:
            self._closed = True
            self._new_frame.notify_all()
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(timeout=5)

    @property
    def closed(self) -> bool:
        return self._closed

    def next_frame(self, after: int, timeout_s: float = 1.0) -> tuple[int, bytes] | None:
        """The JPEG of the first frame newer than ``after``, waiting up to ``timeout_s`` for one
        (None when there is none yet)."""
        with self._new_frame:
            self._new_frame.wait_for(lambda: self._closed or self.frame.version > after, timeout_s)
        return self.frame.jpeg()


def _handler(wall: HttpWall) -> type[BaseHTTPRequestHandler]:
    page = resources.files("station.walls").joinpath("page.html").read_bytes()

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: object) -> None:
            """Requests are not logged: the wall is polled several times a second."""

        def do_GET(self) -> None:
            path = self.path.split("?", 1)[0]
            if path == "/":
                self._send(page, "text/html; charset=utf-8")
            elif path == "/stats.json":
                self._send(json.dumps(wall._stats).encode(), "application/json")
            elif path == "/stream.mjpg":
                self._stream()
            elif path in ("/frame.jpg", "/probe.jpg"):
                self._send_picture(wall.frame if path == "/frame.jpg" else wall.probe)
            elif path.startswith("/faces/") and path.endswith(".jpg") and path[7:-4] in wall.faces:
                self._send_picture(wall.faces[path[7:-4]])
            else:
                self.send_error(HTTPStatus.NOT_FOUND)

        def _send(self, body: bytes, content_type: str) -> None:
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _send_picture(self, picture: _Picture) -> None:
            jpeg = picture.jpeg()
            if jpeg is None:
                self.send_error(HTTPStatus.SERVICE_UNAVAILABLE, "nothing to show yet")
            else:
                self._send(jpeg[1], "image/jpeg")

        def _stream(self) -> None:
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            shown = -1
            try:
                while not wall.closed:
                    jpeg = wall.next_frame(shown)
                    if jpeg is None or jpeg[0] == shown:
                        continue
                    shown = jpeg[0]
                    head = (
                        f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg[1])}\r\n\r\n"
                    )
                    self.wfile.write(head.encode() + jpeg[1] + b"\r\n")
                    self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError):
                return  # the viewer went away

    return Handler
