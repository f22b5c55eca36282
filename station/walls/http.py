"""``http://HOST:PORT``: the web wall for a person at Site B. One static page shows the relit
frame live (MJPEG), the unwrapped probe with its lights drawn on it, the environment faces
with their labels and the live stats in words, with a banner when the lighting is stale or
the Site A camera is away.

It binds to the URI's host, ``127.0.0.1`` unless told otherwise (``http://0.0.0.0:8080``
opens it to the network); port 0 takes any free port, and :attr:`HttpWall.url` says which.
The server is aiohttp on an asyncio loop in a thread of its own, so a viewer costs a
coroutine rather than a thread. The loop's threads hand over references only (``show`` sets
the newest frame and, when someone watches, wakes the streams); pictures are JPEG-encoded
only when a client asks, once per frame or lighting, in a small pool off the server loop.
Each MJPEG viewer gets the newest frame when it is ready for one, so a slow viewer skips
frames and holds up nobody else.

Routes: ``/`` the page, ``/stream.mjpg``, ``/frame.jpg``, ``/probe.jpg``,
``/faces/NAME.jpg``, ``/stats.json``; anything else is 404.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from importlib import resources

import numpy as np
from aiohttp import web

from station.core.errors import StationError
from station.core.products import Lighting
from station.walls.base import Wall, WallFrame
from station.walls.http_pictures import Picture, SharedRender
from station.walls.probe_view import (
    CUBE_FACES,
    environment_faces,
    environment_with_lights,
    parse_wall_directions,
)

__all__ = ["HttpWall"]

BOUNDARY = "station-frame"
START_TIMEOUT_S = 10.0
NO_STORE = {"Cache-Control": "no-store"}


class HttpWall(Wall):
    def __init__(self, target: str, *, walls: str | None = None) -> None:
        host, sep, port_text = target.rstrip("/").rpartition(":")
        if not sep or not port_text.isdigit():
            raise StationError(f"the http wall needs host:port, as in http://127.0.0.1:8080, not {target!r}")
        self.walls = parse_wall_directions(walls) if walls is not None else CUBE_FACES
        self.frame = Picture()
        self.probe = Picture()
        self.faces: dict[str, Picture] = {w.name: Picture() for w in self.walls}
        self._labels = {w.name: w.label for w in self.walls}
        self._record: dict = {}
        self._lighting_version = 0
        self._lighting_time: float | None = None
        self._streams = 0
        self._closed = False
        self._close_lock = threading.Lock()
        self._page = resources.files("station.walls").joinpath("page.html").read_bytes()
        self._encoder = ThreadPoolExecutor(max_workers=2, thread_name_prefix="http-wall-jpeg")
        self._loop = asyncio.new_event_loop()
        self._new_frame = asyncio.Event()  # replaced each time it is set; touched on the loop only
        self._thread = threading.Thread(target=self._loop.run_forever, name="http-wall", daemon=True)
        self._thread.start()
        try:
            port = asyncio.run_coroutine_threadsafe(
                self._start(host or "127.0.0.1", int(port_text)), self._loop
            )
            bound_host, bound_port = port.result(START_TIMEOUT_S)
        except OSError as error:
            self._stop_loop()
            why = error.strerror or "it did not start in time"
            raise StationError(f"the http wall cannot listen on {target}: {why}") from None
        shown_host = f"[{bound_host}]" if ":" in bound_host else bound_host
        self.url = f"http://{shown_host}:{bound_port}/"
        self.name = self.url

    async def _start(self, host: str, port: int) -> tuple[str, int]:
        app = web.Application()
        app.router.add_get("/", self._serve_page)
        app.router.add_get("/stats.json", self._serve_stats)
        app.router.add_get("/stream.mjpg", self._serve_stream)
        app.router.add_get("/frame.jpg", self._serve_frame)
        app.router.add_get("/probe.jpg", self._serve_probe)
        app.router.add_get("/faces/{name}.jpg", self._serve_face)
        self._runner = web.AppRunner(app, access_log=None, shutdown_timeout=2.0)
        await self._runner.setup()
        await web.TCPSite(self._runner, host, port).start()
        bound_host, bound_port = self._runner.addresses[0][:2]
        return bound_host, bound_port

    # -- called from the loop's threads --------------------------------------------------------

    def show(self, frame: WallFrame) -> None:
        self.frame.set(frame.index, frame.srgb8, np.asarray)
        if self._streams and not self._closed:
            with contextlib.suppress(RuntimeError):  # the server loop closed meanwhile
                self._loop.call_soon_threadsafe(self._wake_streams)

    def lighting(self, lighting: Lighting) -> None:
        self._lighting_version += 1
        self._lighting_time = time.time()
        version = self._lighting_version
        self.probe.set(version, lighting, lambda x: environment_with_lights(x.env.radiance, x.lights))
        faces = SharedRender(lambda radiance: environment_faces(radiance, self.walls))
        for name, picture in self.faces.items():
            picture.set(version, lighting.env.radiance, faces.part(name))

    def stats(self, stats: dict) -> None:
        self._record = stats

    def close(self) -> None:
        with self._close_lock:  # the wall's thread and a failed start's clean-up may both close
            if self._closed:
                return
            self._closed = True
        try:
            asyncio.run_coroutine_threadsafe(self._shut_down(), self._loop).result(START_TIMEOUT_S)
        finally:
            self._stop_loop()

    # -- on the server loop --------------------------------------------------------------------

    def _wake_streams(self) -> None:
        event, self._new_frame = self._new_frame, asyncio.Event()
        event.set()

    async def _shut_down(self) -> None:
        self._wake_streams()
        await self._runner.cleanup()

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        if not self._thread.is_alive():
            self._loop.close()
        self._encoder.shutdown(wait=False, cancel_futures=True)

    def stats_record(self) -> dict:
        """What ``/stats.json`` serves: the loop's latest record, the lighting's version and
        time (the wall's own clock when the loop gives none), the faces' names and labels,
        and the time it is served (``served_time``), so the page counts ages on one clock."""
        return {
            "lighting_time": self._lighting_time,
            **self._record,
            "lighting_version": self._lighting_version,
            "faces": list(self.faces),
            "face_labels": self._labels,
            "served_time": round(time.time(), 3),
        }

    async def _serve_page(self, request: web.Request) -> web.Response:
        return web.Response(body=self._page, content_type="text/html", charset="utf-8", headers=NO_STORE)

    async def _serve_stats(self, request: web.Request) -> web.Response:
        return web.Response(
            text=json.dumps(self.stats_record()), content_type="application/json", headers=NO_STORE
        )

    async def _serve_frame(self, request: web.Request) -> web.Response:
        return await self._serve_picture(self.frame)

    async def _serve_probe(self, request: web.Request) -> web.Response:
        return await self._serve_picture(self.probe)

    async def _serve_face(self, request: web.Request) -> web.Response:
        picture = self.faces.get(request.match_info["name"])
        if picture is None:
            raise web.HTTPNotFound()
        return await self._serve_picture(picture)

    async def _serve_picture(self, picture: Picture) -> web.Response:
        jpeg = await picture.jpeg(self._encoder)
        if jpeg is None:
            raise web.HTTPServiceUnavailable(text="nothing to show yet")
        return web.Response(body=jpeg[1], content_type="image/jpeg", headers=NO_STORE)

    async def _serve_stream(self, request: web.Request) -> web.StreamResponse:
        response = web.StreamResponse(
            headers={"Content-Type": f"multipart/x-mixed-replace; boundary={BOUNDARY}", **NO_STORE}
        )
        await response.prepare(request)
        self._streams += 1
        shown = -1
        try:
            while not self._closed:
                if self.frame.version <= shown:
                    await self._next_frame()
                    continue
                jpeg = await self.frame.jpeg(self._encoder)
                if jpeg is None or jpeg[0] == shown:  # nothing new to send: wait, never spin
                    await self._next_frame()
                    continue
                shown = jpeg[0]
                head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg[1])}\r\n\r\n"
                await response.write(head.encode() + jpeg[1] + b"\r\n")  # waits while this viewer is slow
        except ConnectionError:
            pass  # the viewer went away
        finally:
            self._streams -= 1
        return response

    async def _next_frame(self, timeout_s: float = 1.0) -> None:
        """Wait until :meth:`show` announces a frame (or a second passes, or the wall closes)."""
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._new_frame.wait(), timeout_s)
