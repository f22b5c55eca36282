"""Site B's end: one SUB socket connected to Site A, read by one thread.

Each receive drains what has arrived and hands back the messages in order, so after a stall
the caller can skip to the newest instead of replaying a backlog. The socket keeps one
message (``RCVHWM``). A message over ``max_message_bytes`` is refused by the caller's decode,
counted and warned of; libzmq itself refuses any frame over twice that (``MAXMSGSIZE``, so
memory stays bounded), by closing the connection, which is redialled and logged once until a
message comes again. With keys it is a CURVE client that knows Site A's
public key, so a publisher holding another key fails the handshake and is never read.
Connection changes come from the monitor socket (:mod:`.sockets`), within the heartbeat
timeout of a Site A that stopped answering.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import zmq

from station.loop.settings import SitesSettings
from station.loop.sites.endpoints import check_endpoint
from station.loop.sites.keys import SubscriberKeys
from station.loop.sites.sockets import RECONNECT_S, ConnectionEvent, configure, read_event

__all__ = ["LightingSubscriber", "SubscriberState"]

logger = logging.getLogger(__name__)

FRAME_LIMIT_FACTOR = 2
"""libzmq's frame limit is this many times the message limit: a message a little over the
limit reaches the decode, to be counted and warned of, and none can take memory without end."""
MAX_BATCH = 64
"""The most messages one receive drains (a backlog beyond it waits for the next receive)."""


@dataclass
class SubscriberState:
    """The connection to Site A as the monitor reported it."""

    connected: bool = False
    connects: int = 0
    """Handshakes that succeeded (the first connection, then each reconnection)."""
    disconnects: int = 0
    refused: int = 0
    """Handshakes that failed: Site A refused this Site B's key, or holds another key than the one given."""


class LightingSubscriber:
    """Connect to Site A at ``endpoint``; :meth:`receive` from one thread only."""

    def __init__(
        self,
        endpoint: str,
        settings: SitesSettings | None = None,
        keys: SubscriberKeys | None = None,
        *,
        option: str = "--lighting",
    ) -> None:
        """``option``: the command-line option ``endpoint`` came from, for the refusals."""
        self.settings = settings = settings or SitesSettings()
        self.endpoint = check_endpoint(endpoint, role="connect", keys=keys is not None, option=option)
        self.state = SubscriberState()
        self._context = zmq.Context()
        socket = configure(self._context.socket(zmq.SUB), settings)
        socket.setsockopt(zmq.RCVHWM, 1)
        socket.setsockopt(zmq.MAXMSGSIZE, FRAME_LIMIT_FACTOR * settings.max_message_bytes)
        if keys is not None:
            socket.curve_secretkey = keys.secret
            socket.curve_publickey = keys.public
            socket.curve_serverkey = keys.publisher
        socket.setsockopt(zmq.SUBSCRIBE, b"")
        self._monitor = socket.get_monitor_socket()
        socket.connect(self.endpoint)
        self._socket = socket
        self._poller = zmq.Poller()
        self._poller.register(socket, zmq.POLLIN)
        self._poller.register(self._monitor, zmq.POLLIN)
        self._closed = False
        self._refusing = False
        self._heard_since_lost = True
        self._redial_at: float | None = None

    @property
    def source_id(self) -> str:
        return self.endpoint

    @property
    def connected(self) -> bool:
        return self.state.connected

    def report(self) -> dict[str, Any]:
        state = self.state
        return {"connects": state.connects, "disconnects": state.disconnects, "refused": state.refused}

    def request_snapshot(self) -> None:
        """Subscribe again: Site A answers every subscription with its current lighting."""
        self._socket.setsockopt(zmq.SUBSCRIBE, b"")

    def receive(self, timeout_s: float) -> list[list[zmq.Frame]]:
        """The messages that arrived, oldest first, waiting up to ``timeout_s`` for the first
        (an empty list when none came); each message is its frames, not copied."""
        messages: list[list[zmq.Frame]] = []
        ready = dict(self._poller.poll(round(timeout_s * 1000)))
        while self._monitor in ready:
            self._event(read_event(self._monitor))
            ready = dict(self._poller.poll(0))
        if self._redial_at is not None and time.monotonic() >= self._redial_at:
            self._redial()
        if self._socket in ready:
            messages.extend(self._drain())
            self._heard_since_lost = True
        return messages

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._socket.disable_monitor()
        self._monitor.close(linger=0)
        self._socket.close(linger=0)
        self._context.term()

    def __enter__(self) -> LightingSubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _drain(self) -> Iterator[list[zmq.Frame]]:
        for _ in range(MAX_BATCH):
            try:
                yield self._socket.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                return

    def _redial(self) -> None:
        """Dial Site A again where libzmq will not: it ends a connection that broke the protocol
        (a frame over MAXMSGSIZE, a refused or failed CURVE handshake) without redialling it."""
        self._redial_at = None
        with contextlib.suppress(zmq.ZMQError):  # libzmq forgot the endpoint already
            self._socket.disconnect(self.endpoint)
        self._socket.connect(self.endpoint)

    def _event(self, event: ConnectionEvent) -> None:
        state = self.state
        if event.kind == "connected":
            state.connected, self._refusing, self._redial_at = True, False, None
            state.connects += 1
            logger.info("connected to Site A at %s", self.endpoint)
        elif event.kind == "disconnected":
            if state.connected and self._heard_since_lost:  # once until a message comes again
                logger.warning("lost Site A at %s; redialling", self.endpoint)
                self._heard_since_lost = False
            state.connected = False
            state.disconnects += 1
            self._redial_at = time.monotonic() + RECONNECT_S[1]  # unless libzmq says it redials
        elif event.kind == "retrying":
            self._redial_at = None
        elif event.kind in ("refused", "handshake"):
            state.refused += 1
            if self._refusing:  # logged once until a handshake succeeds; each redial fails the same
                return
            self._refusing = True
            logger.warning(
                "Site A at %s refused this Site B, or is not the publisher whose key it holds "
                "(the CURVE handshake failed); check the keys from station keys",
                self.endpoint,
            )
