"""The web wall's front door: which ``Host`` names it answers, and what its ``Server:`` header says.

DNS rebinding lets a page on any site reach a wall on the viewer's own machine or network: the
attacker's name is made to resolve to the wall's address, and the browser then sends the
attacker's name in ``Host``. A rebinding always needs a name the attacker controls, so the wall
answers only names it knows: the address it is bound to (any address of this machine when it
is bound to all of them, as with ``0.0.0.0``, since an address in ``Host`` is never rebound),
``localhost``, ``127.0.0.1`` and ``[::1]`` where it can be reached over loopback, the host the
URI named, and the names given with ``?hosts=``. Any other ``Host``, or none, is answered 421.

The ``Server:`` header of every answer, errors included, is :data:`SERVER` alone, not the
versions of Python and aiohttp; and what anyone on the network can provoke (a request that is
not HTTP, a header past aiohttp's 8 kB) is a debug line of :data:`REQUEST_LOG`, not a traceback
on the operator's terminal.

Every connection that has sent a request is one of the wall's :class:`Connections`: its kernel
send buffer is :data:`SEND_BUFFER_BYTES`, and one whose answers wait in its transport, unread,
for ``timeout_s`` is aborted, whatever it asked for (a picture, the page, the stream), so a
client that asks and never reads holds a frame for seconds, not for ever. Past ``limit`` of
them, a new one is answered 503 and closed.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import socket
import struct
from collections.abc import Iterable
from typing import Any
from urllib.parse import urlsplit

from aiohttp import web, web_response

__all__ = [
    "REQUEST_LOG",
    "SEND_BUFFER_BYTES",
    "SERVER",
    "Connections",
    "HostCheck",
    "drop",
    "host_name",
    "minimal_server_header",
]

logger = logging.getLogger(__name__)

SERVER = "station"
"""The whole ``Server:`` header of the wall's answers."""

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
"""The names a wall reachable over loopback answers to."""

SEND_BUFFER_BYTES = 256 * 1024
"""The kernel's send buffer of every connection's socket (Linux doubles it), in place of its own
growth to 4 MB: a stalled viewer holds a few frames, not a hundred, and a 100 ms link still
carries 5 MB/s."""

_WILDCARDS = frozenset({"", "0.0.0.0", "::"})


def host_name(header: str | None) -> str | None:
    """The host of a ``Host`` header (lower case, an IPv6 address without its brackets, the
    port dropped), or None when there is none or it is not a host and port."""
    if not header:
        return None
    try:
        parts = urlsplit(f"//{header.strip()}")
        parts.port  # noqa: B018 - raises ValueError for a port that is not one
    except ValueError:
        return None
    if parts.username is not None or parts.path or parts.query or parts.fragment:
        return None
    return parts.hostname or None


def _is_address(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


class HostCheck:
    """The names a wall answers; ``bound`` is the address it listens on, ``given`` the host its
    URI named and ``extra`` the names of ``?hosts=``."""

    def __init__(self, bound: str, given: str, extra: Iterable[str] = ()) -> None:
        self.any_address = bound in _WILDCARDS
        given_names = (host_name(name.strip()) for name in extra)  # "[fe80::1]", "wall.local:8080" too
        names = {bound.lower(), given.strip("[]").lower(), *(name for name in given_names if name)}
        if self.any_address or (_is_address(bound) and ipaddress.ip_address(bound).is_loopback):
            names |= LOOPBACK_NAMES
        self.names = frozenset(name for name in names if name and name not in _WILDCARDS)

    def allows(self, header: str | None) -> bool:
        """Whether a request with this ``Host`` header is the wall's to answer."""
        name = host_name(header)
        if name is None:
            return False
        return name in self.names or (self.any_address and _is_address(name))

    def refusal(self) -> web.HTTPMisdirectedRequest:
        """The answer to a request for a name this wall does not know."""
        return web.HTTPMisdirectedRequest(
            text="this wall does not answer to that host name; start it with ?hosts=NAME to answer NAME\n"
        )


def minimal_server_header() -> None:
    """Make :data:`SERVER` the ``Server:`` header of every aiohttp answer in this process.

    aiohttp answers a request it cannot parse (400) before any application or hook sees it,
    with the header its responses default to: ``web_response.SERVER_SOFTWARE``, which names
    the versions of Python and aiohttp. The wall is this process's only aiohttp server."""
    web_response.SERVER_SOFTWARE = SERVER


class _RequestLog(logging.LoggerAdapter):
    """aiohttp's log of one request's failure, which it writes with a traceback, at debug level."""

    def exception(self, msg: object, *args: Any, **kwargs: Any) -> None:
        self.debug(msg, *args, **kwargs)


REQUEST_LOG = _RequestLog(logging.getLogger("station.walls.http.requests"))
"""The logger the wall gives aiohttp for its requests (``-vv`` shows them)."""


def drop(transport: asyncio.Transport) -> None:
    """End a connection at once with a reset, what it has not taken discarded: closing would wait
    for it to read, and so would the kernel for a socket closed with data still to send."""
    connection = transport.get_extra_info("socket")
    if connection is not None:
        with contextlib.suppress(OSError):
            connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    transport.abort()


class Connections:
    """The wall's connections that have sent a request, at most ``limit``; one whose transport
    has held answers it took nothing of for ``timeout_s`` is aborted. Used on the server's event
    loop only.

    A connection takes something when its write buffer is empty or smaller than when last
    seen, so a slow link that reads a large frame for longer than ``timeout_s`` keeps it, and a
    client that never reads (its answers pipelined, unread) is dropped, its buffers with it."""

    def __init__(self, limit: int, timeout_s: float) -> None:
        self.limit, self.timeout_s = limit, timeout_s
        self._seen: dict[asyncio.Transport, tuple[int, float]] = {}  # waiting bytes, since

    def admit(self, transport: asyncio.Transport, now_s: float) -> bool:
        """Whether a request on this transport is answered: it is a known connection, or a new
        one within :attr:`limit` (its send buffer capped, its watch begun)."""
        if transport in self._seen:
            return True
        if len(self._seen) >= self.limit:
            self.check(now_s)  # the ones closed since the last check leave
            if len(self._seen) >= self.limit:
                return False
        connection = transport.get_extra_info("socket")
        if connection is not None:
            with contextlib.suppress(OSError):  # a socket that has just gone
                connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        self._seen[transport] = (0, now_s)
        return True

    def check(self, now_s: float) -> None:
        """Forget the closed connections and abort the ones that took nothing for :attr:`timeout_s`."""
        for transport, (waiting, since) in list(self._seen.items()):
            if transport.is_closing():
                del self._seen[transport]
                continue
            size = transport.get_write_buffer_size()
            if size == 0 or size < waiting:
                since = now_s
            elif now_s - since > self.timeout_s:
                logger.info("the web wall dropped a connection that took nothing for %g s", self.timeout_s)
                drop(transport)
                del self._seen[transport]
                continue
            self._seen[transport] = (size, since)

    async def watch(self) -> None:
        """:meth:`check` every quarter of :attr:`timeout_s` (every second at most), until cancelled."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(min(1.0, self.timeout_s / 4))
            self.check(loop.time())
