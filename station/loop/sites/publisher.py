"""Site A's end: one XPUB socket that sends each lighting message to every Site B, with the
newest lighting kept for late joiners.

A Site B that subscribes (first, or again after a reconnect) is sent the current lighting at
once: the XPUB socket hands Site A every subscription (``XPUB_VERBOSE``), and the publisher
answers it with its last lighting message, the ZeroMQ guide's last-value cache on one port.
The others get that message too and drop it as a duplicate (same session and sequence). Each
subscriber's queue holds one message (``SNDHWM``): a slow one misses updates rather than
building a backlog.

With keys, the socket is a CURVE server and a ZAP handler (:class:`zmq.auth.thread.
ThreadAuthenticator`) accepts only the public keys in the allow list, read again for every new
connection; each refusal is logged with the key. One thread owns the socket; :meth:`publish`
may be called from any thread, and wakes it (:class:`~.sockets.Wakeup`).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import Any

import zmq
from zmq.auth.thread import ThreadAuthenticator

from station.core.errors import StationError
from station.core.lighting_message import message_bytes
from station.loop.settings import SitesSettings
from station.loop.sites.endpoints import check_endpoint
from station.loop.sites.keys import PublisherKeys
from station.loop.sites.sockets import Wakeup, configure, read_event

__all__ = ["LightingPublisher", "PublisherStats"]

logger = logging.getLogger(__name__)


@dataclass
class PublisherStats:
    """What the publisher has done since it started."""

    sent: int = 0
    """Messages handed to the socket (each reaches every subscriber)."""
    bytes_sent: int = 0
    snapshots: int = 0
    """Last-value answers to a new subscription."""
    connections: set[int] = field(default_factory=set)
    """TCP connections open now, by file descriptor (a refused one closes at once; one that never
    starts its handshake stays until libzmq's handshake timeout, 30 s)."""
    refused_keys_count: int = 0
    """Handshakes refused by the allow list (counted in the ZAP thread)."""
    refused_keys: list[str] = field(default_factory=list)
    """The last 100 keys refused, each logged once."""
    failed_handshakes: int = 0
    """Handshakes that failed before a key was shown (counted in the publisher's thread)."""

    @property
    def refused(self) -> int:
        """Connections refused: a key not on the allow list, or a failed CURVE handshake."""
        return self.refused_keys_count + self.failed_handshakes


class _AllowList:
    """The ZAP callback: a subscriber's public key is accepted when it is on the allow list."""

    def __init__(self, keys: PublisherKeys, stats: PublisherStats) -> None:
        self.keys, self.stats = keys, stats

    def callback(self, domain: str, key: bytes) -> bool:
        try:
            allowed = key in self.keys.allowed()
        except Exception:  # the authenticator's thread must live on: this one connection is refused
            logger.exception("could not read the allow list %s", self.keys.allow_list)
            allowed = False
        if allowed:
            return True
        text = key.decode(errors="replace")
        self.stats.refused_keys_count += 1
        if text in self.stats.refused_keys:  # it redials every second: logged once per key
            return False
        self.stats.refused_keys = [*self.stats.refused_keys[-99:], text]
        logger.warning(
            "refused a Site B whose key %s is not on the allow list %s", text, self.keys.allow_list
        )
        return False


class LightingPublisher:
    """Bind ``endpoint`` and publish lighting messages until :meth:`close`."""

    def __init__(
        self, endpoint: str, settings: SitesSettings | None = None, keys: PublisherKeys | None = None
    ) -> None:
        self.settings = settings = settings or SitesSettings()
        self.endpoint = check_endpoint(endpoint, role="bind", keys=keys is not None)
        self.stats = PublisherStats()
        self._context = zmq.Context()
        self._auth: ThreadAuthenticator | None = None
        self._socket = socket = configure(self._context.socket(zmq.XPUB), settings, self.endpoint)
        self._monitor = socket.get_monitor_socket()
        try:
            socket.setsockopt(zmq.XPUB_VERBOSE, 1)
            socket.setsockopt(zmq.SNDHWM, 1)
            if keys is not None:
                self._auth = ThreadAuthenticator(self._context, log=logger)
                self._auth.start()
                self._auth.configure_curve_callback("*", credentials_provider=_AllowList(keys, self.stats))
                socket.curve_secretkey = keys.secret
                socket.curve_publickey = keys.public
                socket.curve_server = True
            socket.bind(self.endpoint)
            self.address = socket.getsockopt_string(zmq.LAST_ENDPOINT)  # tcp://HOST:0: the port chosen
        except zmq.ZMQError as error:
            self._close_sockets()
            raise StationError(f"cannot publish on {endpoint}: {error.strerror}") from None
        self._lock = threading.Lock()
        self._pending: list[list[Any]] = []
        self._latest: list[Any] | None = None
        self._wakeup = Wakeup()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="publisher", daemon=True)
        self._thread.start()

    def publish(self, frames: list[Any], *, keep: bool = True) -> None:
        """Send one message (its frames: bytes or contiguous arrays, sent without copies) to every
        subscriber; ``keep`` makes it the one late joiners get (a lighting, not a confirm). A
        lighting still waiting to go out is replaced by a newer one; a confirm waits behind it."""
        with self._lock:
            if keep:
                self._latest, self._pending = frames, [frames]
            else:  # after the lighting it confirms, in place of an older confirm
                self._pending = [*(waiting for waiting in self._pending if waiting is self._latest), frames]
        self._wakeup.set()

    def close(self) -> None:
        """Stop the publisher's thread (it closes the socket and its wake-up pipe on its way
        out); safe to call again, from any thread."""
        self._closed.set()
        self._wakeup.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5)

    def __enter__(self) -> LightingPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve(self) -> None:
        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        poller.register(self._monitor, zmq.POLLIN)
        poller.register(self._wakeup.fd, zmq.POLLIN)
        try:
            while not self._closed.is_set():
                ready = dict(poller.poll(1000))
                if self._wakeup.fd in ready:
                    self._wakeup.clear()
                    with self._lock:
                        pending, self._pending = self._pending, []
                    for frames in pending:
                        self._send(frames)
                if self._socket in ready:
                    self._subscription(self._socket.recv())
                if self._monitor in ready:
                    self._event()
        except Exception:  # a bug: said, and no Site B is served any more
            logger.exception("publishing on %s failed; no more lightings are sent", self.address)
        finally:
            self._closed.set()
            self._close_sockets()
            self._wakeup.close()

    def _subscription(self, message: bytes) -> None:
        """A subscribe (``\\x01`` + topic) is answered with the last lighting."""
        if not message.startswith(b"\x01"):
            return
        with self._lock:
            latest = self._latest
        if latest is not None:
            self.stats.snapshots += 1
            self._send(latest)

    def _send(self, frames: list[Any]) -> None:
        try:
            self._socket.send_multipart(frames, copy=False)
        except zmq.ZMQError as error:  # a full queue never raises on XPUB; the context closing does
            logger.warning("could not publish a lighting message: %s", error.strerror)
            return
        self.stats.sent += 1
        self.stats.bytes_sent += message_bytes(frames)

    def _event(self) -> None:
        event = read_event(self._monitor)
        if event.kind == "accepted":
            self.stats.connections.add(event.code)
        elif event.kind == "disconnected":
            self.stats.connections.discard(event.code)
        elif event.kind == "handshake":
            self.stats.failed_handshakes += 1
            if self.stats.failed_handshakes not in (1, 10, 100, 1000):  # a redial each second
                return
            logger.warning(
                "refused a connection to %s that failed the CURVE handshake (a Site B holding "
                "another Site A's key, or none; %d so far)",
                self.address,
                self.stats.failed_handshakes,
            )

    def _close_sockets(self) -> None:
        self._socket.disable_monitor()
        self._monitor.close(linger=0)
        self._socket.close(linger=0)
        if self._auth is not None:
            self._auth.stop()
        self._context.term()
