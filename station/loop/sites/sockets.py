"""What both sites set on their sockets, and their connection monitor in words.

Heartbeats are ZMTP's own (``ZMQ_HEARTBEAT_IVL``/``TIMEOUT``/``TTL``): each end pings the other
every ``heartbeat_s``; a peer silent for ``heartbeat_timeout_s`` is dropped and, on Site B,
redialled every 0.1–1 s. So a Site A that was killed, froze or sits behind a stalled network
shows up on Site B as a closed connection within the timeout, even between lighting updates.
The monitor socket reports connections and handshake failures (a wrong key shows up there).
"""

from __future__ import annotations

import contextlib
import os
import threading
from dataclasses import dataclass

import zmq
from zmq.utils.monitor import recv_monitor_message

from station.loop.settings import SitesSettings

__all__ = ["ConnectionEvent", "Wakeup", "configure", "read_event"]

RECONNECT_S = (0.1, 1.0)
"""Site B redials a lost Site A after 0.1 s, doubling up to 1 s."""


@dataclass(frozen=True)
class ConnectionEvent:
    """One monitor event: ``kind`` is ``accepted`` (a connection came in; ``code`` is its file
    descriptor), ``connected`` (a handshake finished), ``disconnected`` (``code``: the file
    descriptor), ``retrying`` (libzmq redials a lost connection itself: not after a protocol
    error), ``refused`` (the peer's key is not accepted) or ``handshake`` (the CURVE handshake
    failed: another server key, or a peer without keys); else ``other``."""

    kind: str
    endpoint: str
    code: int


_KINDS: dict[int, str] = {
    zmq.EVENT_ACCEPTED: "accepted",
    zmq.EVENT_HANDSHAKE_SUCCEEDED: "connected",
    zmq.EVENT_DISCONNECTED: "disconnected",
    zmq.EVENT_CONNECT_RETRIED: "retrying",
    zmq.EVENT_HANDSHAKE_FAILED_AUTH: "refused",
    zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL: "handshake",
    zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL: "handshake",
}


def configure(socket: zmq.Socket, settings: SitesSettings, endpoint: str) -> zmq.Socket:
    """Heartbeats, reconnection, no linger on close, and IPv6 for an ``[address]``."""
    socket.setsockopt(zmq.HEARTBEAT_IVL, round(settings.heartbeat_s * 1000))
    socket.setsockopt(zmq.HEARTBEAT_TIMEOUT, round(settings.heartbeat_timeout_s * 1000))
    socket.setsockopt(zmq.HEARTBEAT_TTL, round(settings.heartbeat_timeout_s * 1000))
    socket.setsockopt(zmq.RECONNECT_IVL, round(RECONNECT_S[0] * 1000))
    socket.setsockopt(zmq.RECONNECT_IVL_MAX, round(RECONNECT_S[1] * 1000))
    socket.setsockopt(zmq.LINGER, 0)
    if "[" in endpoint:  # only then: with IPv6 on, 127.0.0.1 is bound as [::ffff:127.0.0.1]
        socket.setsockopt(zmq.IPV6, 1)
    return socket


def read_event(monitor: zmq.Socket) -> ConnectionEvent:
    """The next event on a monitor socket (call when it polls readable)."""
    event = recv_monitor_message(monitor)
    endpoint = event.get("endpoint", b"")
    text = endpoint.decode(errors="replace") if isinstance(endpoint, bytes) else str(endpoint)
    return ConnectionEvent(_KINDS.get(event["event"], "other"), text, int(event.get("value", 0)))


class Wakeup:
    """A pipe a socket's own thread polls beside its sockets, so another thread can wake it
    (ZeroMQ sockets may not be touched from two threads). Setting it after it is closed does
    nothing; a full pipe already wakes the thread, so a set never blocks."""

    def __init__(self) -> None:
        self.fd, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._lock = threading.Lock()
        self._open = True

    def set(self) -> None:
        with self._lock:
            if self._open:
                with contextlib.suppress(BlockingIOError):
                    os.write(self._write, b"\0")

    def clear(self) -> None:
        os.read(self.fd, 4096)

    def close(self) -> None:
        with self._lock:
            if self._open:
                self._open = False
                os.close(self.fd)
                os.close(self._write)
