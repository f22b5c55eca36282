"""The network stall of part 7: :class:`HoldingProxy`, a loopback TCP proxy that, while held,
forwards nothing but keeps reading, as a stalled network's queues would, and records who closed
each connection and what it dropped."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from typing import Any

__all__ = ["HoldingProxy"]


class _Pipe:
    """One direction of a proxied connection: forwards, or buffers while held."""

    def __init__(self, source: socket.socket, target: socket.socket, held: bool) -> None:
        self.source, self.target = source, target
        self.lock = threading.Lock()
        self.held = held
        self.buffer: list[bytes] = []
        self.forwarded = 0
        self.buffered = 0

    def pump(self) -> str:
        """Forward until either side closes; what ended it."""
        try:
            while True:
                data = self.source.recv(1 << 16)
                if not data:
                    return "closed"
                with self.lock:
                    if self.held:
                        self.buffer.append(data)
                        self.buffered += len(data)
                    else:
                        self.target.sendall(data)
                        self.forwarded += len(data)
        except OSError:
            return "error"

    def hold(self) -> None:
        with self.lock:
            self.held = True

    def release(self) -> None:
        with self.lock:
            self.held = False
            data, self.buffer = b"".join(self.buffer), []
            self.buffered = 0
            if data:
                with contextlib.suppress(OSError):
                    self.target.sendall(data)
                    self.forwarded += len(data)


class HoldingProxy:
    """A TCP proxy on loopback to ``upstream`` (host, port) that can stall like a network.

    It forwards both ways until :meth:`hold`; then it forwards nothing but goes on reading both
    sides, so the connections stay open and what either peer sends is buffered, as a stalled
    network's queues would hold it; :meth:`release` sends what it holds, in order, and
    forwarding goes on. A connection accepted while held is held too. When either side closes,
    the proxy closes the other, and what it held for them is dropped: :attr:`events` says who
    closed each connection, when, and how much it dropped.
    """

    def __init__(self, upstream: tuple[str, int], host: str = "127.0.0.1") -> None:
        self.upstream = upstream
        self._server = socket.create_server((host, 0))
        self._server.settimeout(0.1)
        self.port = self._server.getsockname()[1]
        self.address = f"tcp://{host}:{self.port}"
        self.events: list[dict[str, Any]] = []
        self.connections = 0
        self._lock = threading.Lock()
        self._held = False
        self._pipes: list[_Pipe] = []
        self._sockets: list[socket.socket] = []
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="proxy", daemon=True)
        self._thread.start()

    def hold(self) -> None:
        with self._lock:
            self._held = True
            pipes = list(self._pipes)
        for pipe in pipes:
            pipe.hold()

    def release(self) -> None:
        with self._lock:
            self._held = False
            pipes = list(self._pipes)
        for pipe in pipes:
            pipe.release()

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=2)
        self._server.close()
        with self._lock:
            sockets = list(self._sockets)
        for sock in sockets:
            _shut(sock)

    def __enter__(self) -> HoldingProxy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            client.settimeout(None)
            try:
                upstream = socket.create_connection(self.upstream, timeout=5)
            except OSError:
                client.close()
                continue
            upstream.settimeout(None)
            with self._lock:
                self.connections += 1
                number = self.connections
                up = _Pipe(client, upstream, self._held)
                down = _Pipe(upstream, client, self._held)
                self._pipes += [up, down]
                self._sockets += [client, upstream]
            ended = threading.Event()
            for pipe, side in ((up, "client"), (down, "upstream")):
                threading.Thread(
                    target=self._run, args=(pipe, (up, down), side, number, ended), daemon=True
                ).start()

    def _run(
        self, pipe: _Pipe, pair: tuple[_Pipe, _Pipe], side: str, number: int, ended: threading.Event
    ) -> None:
        how = pipe.pump()
        with self._lock:
            first = not ended.is_set()
            ended.set()
            if first:
                dropped = sum(p.buffered for p in pair)
                self.events.append(
                    {
                        "time": time.time(),
                        "connection": number,
                        "closed_by": side,
                        "how": how,
                        "dropped": dropped,
                    }
                )
            for p in pair:
                if p in self._pipes:
                    self._pipes.remove(p)
        for p in pair:
            _shut(p.source)


def _shut(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)
    with contextlib.suppress(OSError):
        sock.close()
