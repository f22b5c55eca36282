"""What the child roles write and read: :class:`Output`, their ``KIND {json}`` records on
stdout (read back by :meth:`~station.bench.sites.processes.Child.records`), :class:`Acks`,
a publisher role's subscriber acknowledgements, and :func:`acked_publisher`, the two together."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import zmq

from station.loop.settings import SitesSettings
from station.loop.sites.keys import PublisherKeys
from station.loop.sites.publisher import LightingPublisher

__all__ = ["Acks", "Output", "acked_publisher"]


class Output:
    """A child's stdout as ``KIND {json}`` lines, each flushed as it is written."""

    def write(self, kind: str, **fields: Any) -> None:
        sys.stdout.write(f"{kind} {json.dumps(fields)}\n")
        sys.stdout.flush()


class Acks:
    """The subscriber's acknowledgements (their sequence numbers), on a PULL socket."""

    def __init__(self, context: zmq.Context) -> None:
        self.socket = context.socket(zmq.PULL)
        self.socket.setsockopt(zmq.LINGER, 0)
        port = self.socket.bind_to_random_port("tcp://127.0.0.1")
        self.address = f"tcp://127.0.0.1:{port}"

    def wait(self, sequence: int, timeout_s: float) -> bool:
        """Whether ``sequence`` was acknowledged within ``timeout_s`` (older ones are passed over)."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            if self.socket.poll(round(left * 1000)) and int(self.socket.recv_string()) == sequence:
                return True
        return False


@contextmanager
def acked_publisher(
    sites: SitesSettings, keys: PublisherKeys | None, out: Output
) -> Iterator[tuple[LightingPublisher, Acks]]:
    """A publisher on a free loopback port and the socket its subscriber acknowledges on, both
    announced on ``out`` (an ``address`` record), closed on the way out."""
    context = zmq.Context()
    acks = Acks(context)
    try:
        with LightingPublisher("tcp://127.0.0.1:0", sites, keys) as publisher:
            out.write("address", address=publisher.address, ack=acks.address)
            yield publisher, acks
    finally:
        acks.socket.close()
        context.term()
