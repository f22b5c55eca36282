"""Which ZeroMQ addresses a site may use, and the rule that plain TCP stays on this machine.

Without keys the messages are neither encrypted nor authenticated: anyone who can reach the
port could read Site A's lighting or, worse, feed Site B a forged one. So without ``--keys``
both sites refuse every address but loopback (127.0.0.0/8, ::1, ``localhost``) and ``ipc://``,
and say how to make keys.
"""

from __future__ import annotations

import ipaddress
import re

from station.core.errors import StationError

__all__ = ["DEFAULT_PORT", "check_endpoint", "is_loopback"]

DEFAULT_PORT = 5556
_TCP = re.compile(r"tcp://(?P<host>\[[0-9A-Fa-f:.]+\]|[^:/\[\]\s]+):(?P<port>\d+)")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name, an address or ``[v6]``) names only this machine."""
    host = host.strip("[]").lower()
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_endpoint(text: str, *, role: str, keys: bool, option: str | None = None) -> str:
    """``text`` as a ZeroMQ endpoint for Site A's ``bind`` or Site B's ``connect`` (``role``),
    refused in one sentence naming ``option`` (default ``--bind`` or ``--lighting``) when it is
    not ``tcp://HOST:PORT`` or ``ipc://PATH``, or when it leaves this machine without ``keys``."""
    option = option or ("--bind" if role == "bind" else "--lighting")
    if text.startswith("ipc://") and len(text) > len("ipc://") and text.isprintable():
        return text
    match = _TCP.fullmatch(text)
    if match is None:
        raise StationError(
            f"{option} {text!r} is not a ZeroMQ address; write tcp://HOST:{DEFAULT_PORT} "
            + ("(tcp://*:PORT binds every interface)" if role == "bind" else "with Site A's host")
        )
    host, port = match["host"], int(match["port"])
    lowest = 0 if role == "bind" else 1  # Site A may bind port 0: the system picks a free one
    if not lowest <= port <= 65535:
        raise StationError(f"{option} {text!r}: port {port} is not {lowest} to 65535")
    if host == "*" and role != "bind":
        raise StationError(f"{option} {text!r}: Site B connects to Site A's host, not to *")
    if not keys and not (host != "*" and is_loopback(host)):
        raise StationError(
            f"{option} {text} leaves this machine, and without keys anyone on the way could read or "
            "forge the lighting; make keys with `station keys --out DIR` and pass --keys "
            "(or use tcp://127.0.0.1:PORT on one machine)"
        )
    return text
