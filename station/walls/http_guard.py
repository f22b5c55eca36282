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
"""

from __future__ import annotations

import ipaddress
import logging
from collections.abc import Iterable
from typing import Any
from urllib.parse import urlsplit

from aiohttp import web, web_response

__all__ = ["REQUEST_LOG", "SERVER", "HostCheck", "host_name", "minimal_server_header"]

SERVER = "station"
"""The whole ``Server:`` header of the wall's answers."""

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
"""The names a wall reachable over loopback answers to."""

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
        names = {bound.lower(), given.strip("[]").lower(), *(name.strip().lower() for name in extra)}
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
