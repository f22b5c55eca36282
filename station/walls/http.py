"""``http://HOST:PORT``: the web wall for a person at Site B. One static page shows the relit
frame live (MJPEG), the unwrapped probe with its lights drawn on it, the environment faces
with their labels and the live stats in words, with a banner when the lighting is stale or
the Site A camera is away.

It binds to the URI's host, ``127.0.0.1`` unless told otherwise (``http://0.0.0.0:8080``
opens it to the network); port 0 takes any free port, and :attr:`HttpWall.url` says which.
The server is aiohttp on an asyncio loop in a thread of its own, so a viewer costs a
coroutine rather than a thread. The loop's threads hand over references only (``show`` sets
the newest frame and, when someone watches, starts sending it); pictures are JPEG-encoded
only when a client asks, once per frame or lighting, in a small pool off the server loop.
Each new frame is written in one pass to every MJPEG viewer that has taken the one before
(:mod:`station.walls.http_stream`), so a slow viewer skips frames, nothing is queued for it,
and it holds up nobody else.

Under load and abuse (issue 16): at most :data:`MAX_VIEWERS` MJPEG streams at once
(``?viewers=N``), the next answered 503; a viewer that has taken no frame for
:data:`TIMEOUT_S` seconds (``?timeout_s=S``), and a connection that has sent no whole request
in that time (an idle socket, a slowloris), or has taken nothing of its answers in that time
(a client that asks for pictures and never reads them), is closed; at most
:data:`CONNECTIONS_PER_VIEWER` connections a viewer are served at once, the next answered 503
and closed; only known ``Host`` names are answered,
421 otherwise (``?hosts=wall.local,10.0.0.5`` adds names: :mod:`station.walls.http_guard`),
and ``Server:`` says ``station`` alone.

Routes: ``/`` the page, ``/stream.mjpg``, ``/frame.jpg``, ``/probe.jpg``,
``/faces/NAME.jpg``, ``/stats.json``; anything else is 404.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import threading
import time
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from importlib import resources

import numpy as np
from aiohttp import web

from station.core.errors import StationError
from station.core.products import Lighting
from station.walls.base import Wall, WallFrame
from station.walls.http_guard import REQUEST_LOG, Connections, HostCheck, minimal_server_header
from station.walls.http_pictures import Picture, SharedRender
from station.walls.http_stream import Viewers
from station.walls.probe_view import (
    CUBE_FACES,
    environment_faces,
    environment_with_lights,
    parse_wall_directions,
)

__all__ = ["CONNECTIONS_PER_VIEWER", "MAX_VIEWERS", "TIMEOUT_S", "HttpWall"]

logger = logging.getLogger(__name__)

BOUNDARY = "station-frame"
START_TIMEOUT_S = 10.0
NO_STORE = {"Cache-Control": "no-store"}
Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]

MAX_VIEWERS = 256
"""MJPEG streams served at once (``?viewers=N``); the next viewer is answered 503 with a
``Retry-After``. A viewer costs its socket's buffers (at most ~0.5 MB) and a few microseconds
of the server's thread a frame; on two cores, 200 of them cost the live loop 5% of its fps
(``station bench web --loop``), so the bound leaves room above that."""

TIMEOUT_S = 10.0
"""Seconds a viewer may take no frame, or a connection send no whole request or take nothing of
its answers (``?timeout_s=S``), before it is closed: a stalled phone, a slowloris, a client that
never reads or an idle socket holds nothing longer."""

CONNECTIONS_PER_VIEWER = 6
"""Connections served at once, for each of ``?viewers=N``: a browser's page opens up to six (its
limit for one host), the stream and its pictures, and keeps them for ``timeout_s``. Each holds at
most one answer in user space and the send buffer in the kernel."""

BACKLOG = 1024
"""Connections the kernel holds while the server accepts them (aiohttp's default is 128), so
that 200 viewers arriving at once wait rather than retry."""


class HttpWall(Wall):
    def __init__(
        self,
        target: str,
        *,
        walls: str | None = None,
        hosts: str = "",
        viewers: int = MAX_VIEWERS,
        timeout_s: float = TIMEOUT_S,
    ) -> None:
        host, port = _host_and_port(target)
        if viewers < 1:
            raise StationError(f"the http wall needs viewers=1 or more, not {viewers}")
        if not (0 < timeout_s < math.inf):
            raise StationError(
                f"the http wall's timeout_s must be a positive number of seconds, not {timeout_s}"
            )
        self.viewers, self.timeout_s = viewers, timeout_s
        self.walls = parse_wall_directions(walls) if walls is not None else CUBE_FACES
        self.frame = Picture()
        self.probe = Picture()
        self.faces: dict[str, Picture] = {w.name: Picture() for w in self.walls}
        self._labels = {w.name: w.label for w in self.walls}
        self._record: dict = {}
        self._lighting_version = 0
        self._lighting_time: float | None = None
        self._viewers = Viewers(viewers, timeout_s, BOUNDARY)  # touched on the server loop only
        self._connections = Connections(CONNECTIONS_PER_VIEWER * viewers, timeout_s)  # so is this
        self._sending: asyncio.Task | None = None
        self._watching: asyncio.Task | None = None
        self._closed = False
        self._close_lock = threading.Lock()
        self._page = resources.files("station.walls").joinpath("page.html").read_bytes()
        self._encoder = ThreadPoolExecutor(max_workers=2, thread_name_prefix="http-wall-jpeg")
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="http-wall", daemon=True)
        self._thread.start()
        try:
            started = asyncio.run_coroutine_threadsafe(self._start(host, port, hosts), self._loop)
            bound_host, bound_port = started.result(START_TIMEOUT_S)
        except OSError as error:
            self._stop_loop()
            why = error.strerror or "it did not start in time"
            raise StationError(f"the http wall cannot listen on {target}: {why}") from None
        shown_host = f"[{bound_host}]" if ":" in bound_host else bound_host
        self.url = f"http://{shown_host}:{bound_port}/"
        self.name = self.url

    async def _start(self, host: str, port: int, hosts: str) -> tuple[str, int]:
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._serve_page)
        app.router.add_get("/stats.json", self._serve_stats)
        app.router.add_get("/stream.mjpg", self._serve_stream)
        app.router.add_get("/frame.jpg", self._serve_frame)
        app.router.add_get("/probe.jpg", self._serve_probe)
        app.router.add_get("/faces/{name}.jpg", self._serve_face)
        self._runner = web.AppRunner(
            app,
            access_log=None,
            logger=REQUEST_LOG,
            shutdown_timeout=2.0,
            keepalive_timeout=self.timeout_s,  # a connection with no whole request in that time is closed
            handler_cancellation=True,  # a viewer that leaves frees its place at once
        )
        minimal_server_header()
        await self._runner.setup()
        await web.TCPSite(self._runner, host, port, backlog=BACKLOG).start()
        bound_host, bound_port = self._runner.addresses[0][:2]
        self._hosts = HostCheck(bound_host, host, hosts.split(","))  # before any request is handled
        self._watching = self._loop.create_task(self._connections.watch())
        return bound_host, bound_port

    # -- called from the loop's threads --------------------------------------------------------

    def show(self, frame: WallFrame) -> None:
        self.frame.set(frame.index, frame.srgb8, np.asarray)
        if self._viewers.all and not self._closed:
            with contextlib.suppress(RuntimeError):  # the server loop closed meanwhile
                self._loop.call_soon_threadsafe(self._send_frames)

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

    def _send_frames(self) -> None:
        """Start sending the newest frame to the viewers, unless that is under way."""
        if self._sending is None and self._viewers.all and not self._closed:
            self._sending = self._loop.create_task(self._send_newest())

    async def _send_newest(self) -> None:
        """The newest frame to every viewer ready for it (encoded once), again while
        :meth:`show` brings newer ones meanwhile."""
        try:
            while not self._closed:
                jpeg = await self.frame.jpeg(self._encoder)
                if jpeg is None:
                    return
                self._viewers.offer(*jpeg, self._loop.time())
                if self.frame.version == jpeg[0]:
                    return
        except Exception as error:  # a frame that cannot be encoded: the next one may be
            logger.warning("the web wall could not send a frame (%s)", error)
        finally:
            self._sending = None

    async def _shut_down(self) -> None:
        for task in (self._sending, self._watching):
            if task is not None:
                task.cancel()
        self._viewers.end_all()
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

    @web.middleware
    async def _guard(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        """Each request's Host checked, and its connection counted and watched (or refused)."""
        if request.transport is None:
            raise ConnectionResetError("the client has gone")
        if not self._connections.admit(request.transport, self._loop.time()):
            busy = web.Response(
                status=503,
                text=f"this wall already serves {self._connections.limit} connections; try again later\n",
                headers={"Retry-After": "10", **NO_STORE},
            )
            busy.force_close()
            return busy
        if not self._hosts.allows(request.headers.get("Host")):
            raise self._hosts.refusal()
        return await handler(request)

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
        if self._viewers.full():
            raise web.HTTPServiceUnavailable(
                text=f"this wall already serves {self.viewers} viewers; try again later\n",
                headers={"Retry-After": "10", **NO_STORE},
            )
        response = web.StreamResponse(
            headers={"Content-Type": f"multipart/x-mixed-replace; boundary={BOUNDARY}", **NO_STORE}
        )
        if request.method == "HEAD":
            return response
        if request.transport is None:
            raise ConnectionResetError("the viewer has gone")
        viewer = self._viewers.join(request.transport, self._loop.time())  # its place, taken now
        try:
            await response.prepare(request)
            viewer.chunked = response.headers.get("Transfer-Encoding") == "chunked"
            self._send_frames()  # the newest frame at once
            await viewer.done  # dropped, or the wall closes; cancelled when the viewer leaves
        finally:
            self._viewers.leave(viewer)
        return response


def _host_and_port(target: str) -> tuple[str, int]:
    """The host (``127.0.0.1`` when none is given) and port of a ``host:port`` target."""
    host, sep, port_text = target.rstrip("/").rpartition(":")
    if not sep or not (port_text.isascii() and port_text.isdigit()):
        raise StationError(f"the http wall needs host:port, as in http://127.0.0.1:8080, not {target!r}")
    port = int(port_text)
    if port > 65535:
        raise StationError(f"the http wall's port must be 0 to 65535 (0 takes any free one), not {port}")
    return host.strip("[]") or "127.0.0.1", port
