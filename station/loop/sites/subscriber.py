"""Site B's end: one SUB socket connected to Site A, owned by a reader thread of its own.

The reader thread reads everything as it arrives, so libzmq always sees Site A's heartbeats
(a socket left unread behind a full queue is dropped at the heartbeat timeout, and libzmq
4.3.5 then aborts the process: zeromq/libzmq#3937). What it read waits in an inbox that keeps
only the newest lighting (and the one before, should the newest be refused) with the
messages after it: a stall or a busy Site B gets the newest lighting, not a backlog
(``backlog_dropped`` counts what was skipped). :meth:`receive` hands the inbox over.

A message over ``max_message_bytes`` is refused by the caller's decode, counted and warned of;
libzmq itself refuses any frame over twice that (``MAXMSGSIZE``, so memory stays bounded) by
closing the connection. libzmq does not redial after such a protocol error, nor after a
refused handshake, so the reader does, backing off from 1 s to 30 s. With keys it is a CURVE
client that knows Site A's public key, so a publisher holding another key fails the handshake
and is never read. Connection changes come from the monitor socket (:mod:`.sockets`).
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import zmq

from station.core.errors import StationError
from station.core.lighting_decode import header_kind
from station.core.lighting_message import ARRAYS
from station.loop.settings import SitesSettings
from station.loop.sites.endpoints import check_endpoint
from station.loop.sites.keys import SubscriberKeys
from station.loop.sites.sockets import ConnectionEvent, Wakeup, configure, read_event

__all__ = ["LightingSubscriber", "SubscriberState"]

logger = logging.getLogger(__name__)

FRAME_LIMIT_FACTOR = 2
"""libzmq's frame limit is this many times the message limit: a message a little over the
limit reaches the decode, to be counted and warned of, and none can take memory without end."""
QUEUE = 16
"""Messages libzmq may hold for the reader thread (RCVHWM): slack, never reached while it reads."""
INBOX = 64
"""The most messages the inbox holds after its newest lighting (the oldest go first)."""
REDIAL_S = (1.0, 30.0)
"""The reader's own redials after libzmq gave up on a connection: after 1 s, doubling to 30 s."""
POLL_MS = 100
MAX_FRAMES = 1 + len(ARRAYS)
"""The most frames a lighting message holds: its header and each array once."""
MAX_DRAIN = 1024
"""The most messages one pass of the reader takes before it looks at its events again."""


@dataclass
class SubscriberState:
    """The connection to Site A as the monitor reported it."""

    connected: bool = False
    connects: int = 0
    """Handshakes that succeeded (the first connection, then each reconnection)."""
    disconnects: int = 0
    refused: int = 0
    """Handshakes that failed: Site A refused this Site B's key, or holds another key than the one given."""
    backlog_dropped: int = 0
    """Messages a newer lighting replaced in the inbox before Site B took them."""


class LightingSubscriber:
    """Connect to Site A at ``endpoint`` and read it until :meth:`close`."""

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
        self._socket = socket = configure(self._context.socket(zmq.SUB), settings, self.endpoint)
        self._monitor = socket.get_monitor_socket()
        try:
            socket.setsockopt(zmq.RCVHWM, QUEUE)
            socket.setsockopt(zmq.MAXMSGSIZE, FRAME_LIMIT_FACTOR * settings.max_message_bytes)
            if keys is not None:
                socket.curve_secretkey = keys.secret
                socket.curve_publickey = keys.public
                socket.curve_serverkey = keys.publisher
            socket.setsockopt(zmq.SUBSCRIBE, b"")
            socket.connect(self.endpoint)
        except zmq.ZMQError as error:
            self._close_sockets()
            raise StationError(f"{option} {endpoint}: {error.strerror}") from None
        self._inbox: list[list[zmq.Frame]] = []
        self._ready = threading.Condition()
        self._wakeup = Wakeup()
        self._closed = threading.Event()
        self._snapshot_wanted = False
        self._refusing = False
        self._handshake_failed = False
        self._heard_since_lost = True
        self._redial_at: float | None = None
        self._redial_every_s = REDIAL_S[0]
        self._failure: str | None = None
        self._thread = threading.Thread(target=self._read, name="subscriber", daemon=True)
        self._thread.start()

    @property
    def source_id(self) -> str:
        return self.endpoint

    @property
    def connected(self) -> bool:
        return self.state.connected

    def report(self) -> dict[str, Any]:
        state = self.state
        return {
            "connects": state.connects,
            "disconnects": state.disconnects,
            "refused": state.refused,
            "backlog_dropped": state.backlog_dropped,
        }

    def request_snapshot(self) -> None:
        """Subscribe again: Site A answers every subscription with its current lighting."""
        self._snapshot_wanted = True
        self._wakeup.set()

    def receive(self, timeout_s: float) -> list[list[zmq.Frame]]:
        """The messages read since the last call, oldest first (the newest lighting and what
        came after it), waiting up to ``timeout_s`` for one; each message is its frames."""
        with self._ready:
            self._ready.wait_for(lambda: self._inbox or self._closed.is_set(), timeout_s)
            messages, self._inbox = self._inbox, []
        if self._failure is not None and not messages:
            raise StationError(f"reading Site A at {self.endpoint} failed: {self._failure}")
        return messages

    def close(self) -> None:
        """Stop the reader thread (it closes the socket and its wake-up pipe on its way out);
        safe to call again, from any thread."""
        self._closed.set()
        self._wakeup.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        with self._ready:
            self._ready.notify_all()

    def __enter__(self) -> LightingSubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read(self) -> None:
        poller = zmq.Poller()
        for item in (self._socket, self._monitor, self._wakeup.fd):
            poller.register(item, zmq.POLLIN)
        try:
            while not self._closed.is_set():
                ready = dict(poller.poll(POLL_MS))
                if self._wakeup.fd in ready:
                    self._wakeup.clear()
                while self._monitor.poll(0):
                    self._event(read_event(self._monitor))
                self._redial_if_due()
                if self._snapshot_wanted:
                    self._snapshot_wanted = False
                    self._socket.setsockopt(zmq.SUBSCRIBE, b"")
                if self._socket in ready:
                    self._keep(list(self._drain()))
        except zmq.ZMQError as error:  # the caller's next receive says so
            self._failure = error.strerror
        except Exception as error:  # a bug: said, not a silent thread and a receive that spins
            self._failure = f"{type(error).__name__}: {error}"
            logger.exception("reading Site A at %s failed", self.endpoint)
        finally:
            self.state.connected = False
            self._close_sockets()
            self._wakeup.close()
            self._closed.set()
            with self._ready:
                self._ready.notify_all()

    def _drain(self) -> Iterator[list[zmq.Frame]]:
        """What has arrived, each message cut to the frames a lighting can hold (MAXMSGSIZE caps
        each frame, not their number: a longer one is then refused by its listing, and counted)."""
        for _ in range(MAX_DRAIN):
            try:
                yield self._socket.recv_multipart(zmq.NOBLOCK, copy=False)[:MAX_FRAMES]
            except zmq.Again:
                return

    def _keep(self, messages: list[list[zmq.Frame]]) -> None:
        """Add what was read to the inbox, which keeps its two newest lightings and the rest
        after the older of them (at most :data:`INBOX` messages)."""
        if not messages:
            return
        self._heard_since_lost = True
        with self._ready:
            inbox = self._inbox + messages
            lightings = [i for i, frames in enumerate(inbox) if header_kind(frames[0].buffer) == "lighting"]
            start = max(lightings[-2] if len(lightings) >= 2 else 0, len(inbox) - INBOX)
            kept = inbox[start:]
            if lightings and lightings[-1] < start:  # never the newest lighting, behind many confirms
                kept = [inbox[lightings[-1]], *inbox[start + 1 :]]
            self.state.backlog_dropped += len(inbox) - len(kept)
            self._inbox = kept
            self._ready.notify_all()

    def _redial_if_due(self) -> None:
        """Dial Site A again where libzmq will not: it ends a connection that broke the protocol
        (a frame over MAXMSGSIZE, a refused or failed CURVE handshake) without redialling it."""
        if self._redial_at is None or time.monotonic() < self._redial_at:
            return
        self._redial_at, self._handshake_failed = None, False
        with contextlib.suppress(zmq.ZMQError):  # libzmq forgot the endpoint already
            self._socket.disconnect(self.endpoint)
        self._socket.connect(self.endpoint)

    def _event(self, event: ConnectionEvent) -> None:
        state = self.state
        if event.kind == "connected":
            state.connected, self._refusing, self._handshake_failed = True, False, False
            state.connects += 1
            logger.info("connected to Site A at %s", self.endpoint)
        elif event.kind == "disconnected":
            if self._heard_since_lost:  # the first loss since a message came: say so, redial soon
                if state.connected:
                    logger.warning("lost Site A at %s; redialling", self.endpoint)
                self._heard_since_lost = False
                self._redial_every_s = REDIAL_S[0]
            state.connected = False
            state.disconnects += 1
            self._redial_at = time.monotonic() + self._redial_every_s  # unless libzmq redials
            self._redial_every_s = min(2 * self._redial_every_s, REDIAL_S[1])
        elif event.kind == "retrying":
            if self._handshake_failed:  # libzmq would redial a failed handshake every 0.1 s (Site A
                self._handshake_failed = False  # holds another key): the backed-off redial does it
                with contextlib.suppress(zmq.ZMQError):
                    self._socket.disconnect(self.endpoint)
            else:
                self._redial_at = None  # a lost connection: libzmq redials it itself
        elif event.kind in ("refused", "handshake"):
            state.refused += 1
            self._handshake_failed = True
            if self._refusing:  # logged once until a handshake succeeds; each redial fails the same
                return
            self._refusing = True
            logger.warning(
                "Site A at %s refused this Site B's key (check the keys from station keys)"
                if event.kind == "refused"
                else "the handshake with Site A at %s failed: it holds another key than this Site B's "
                "publisher.key, speaks no CURVE, or stalled before answering",
                self.endpoint,
            )

    def _close_sockets(self) -> None:
        self._socket.disable_monitor()
        self._monitor.close(linger=0)
        self._socket.close(linger=0)
        self._context.term()
