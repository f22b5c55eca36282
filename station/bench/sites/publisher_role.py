"""The ``publisher`` child role: a Site A's sending end alone, for parts 5 and 6, publishing the
real lighting again and again, in lockstep with one subscriber's acknowledgements or at a rate."""

from __future__ import annotations

import json
import pickle
import sys
import threading
import time
from pathlib import Path
from typing import Any

from station.bench.sites.plan import START_TIMEOUT_S
from station.bench.sites.processes import wait_for
from station.bench.sites.role_io import Acks, Output, acked_publisher
from station.bench.sites.shared import cpu_s, material
from station.core.errors import StationError
from station.core.lighting_message import Origin, encode_lighting, message_bytes
from station.loop.config import load_config
from station.loop.sites.keys import PublisherKeys
from station.loop.sites.publisher import LightingPublisher

__all__ = ["publisher_role"]


class _Stamper:
    """A ready message again with a new sequence and the send time as its capture time: the
    arrays' frames are reused as they are, only the header is made anew."""

    def __init__(self, frames: list[Any]) -> None:
        self.header = json.loads(bytes(memoryview(frames[0])))
        self.arrays = frames[1:]

    def __call__(self, sequence: int) -> list[Any]:
        header = {**self.header, "sequence": sequence, "captured": time.time()}
        return [json.dumps(header).encode(), *self.arrays]


def publisher_role(options: dict[str, Any], stop: threading.Event) -> None:
    """A Site A's sending end alone: a :class:`LightingPublisher` sending the pickled real
    lighting again and again, each with a new sequence and its send time. Mode ``lockstep``:
    ``count`` messages, each once the subscriber acknowledged the one before. Mode ``rate``:
    after a line on stdin, ``hz`` a second for ``seconds``. Both first publish sequence 0, kept
    as the snapshot every late joiner gets. It writes the CPU and wall seconds of the run."""
    settings = load_config(options["config"])
    keys = PublisherKeys.load(options["keys"]) if options.get("keys") else None
    lighting = pickle.loads(Path(options["lighting"]).read_bytes())
    stamp = _Stamper(
        encode_lighting(lighting, Origin("bench", "bench-a", 0, time.time()), material=material(settings))
    )
    out = Output()
    with acked_publisher(settings.sites, keys, out) as (publisher, acks):
        first = stamp(0)
        publisher.publish(first)
        size = message_bytes(first)
        if options["mode"] == "lockstep":
            cpu, wall, sent, lost = _lockstep(publisher, stamp, acks, options["count"])
        else:
            cpu, wall, sent, lost = _at_rate(publisher, stamp, options["hz"], options["seconds"])
        out.write("result", cpu=cpu, wall=wall, sent=sent, lost=lost, bytes=size)
        sys.stdin.readline()  # the socket closes without linger: wait for SIGTERM, once all arrived


def _lockstep(
    publisher: LightingPublisher, stamp: _Stamper, acks: Acks, count: int
) -> tuple[float, float, int, int]:
    """Once the snapshot is acknowledged, ``count`` messages, each once the one before was: the
    CPU and wall seconds, the messages sent and the acknowledgements lost."""
    if not acks.wait(0, START_TIMEOUT_S):
        raise StationError("the subscriber never acknowledged the first message")
    cpu, wall, lost = cpu_s(), time.perf_counter(), 0
    for sequence in range(1, count + 1):
        publisher.publish(stamp(sequence))
        lost += not acks.wait(sequence, 5.0)
    return cpu_s() - cpu, time.perf_counter() - wall, count, lost


def _at_rate(
    publisher: LightingPublisher, stamp: _Stamper, hz: float, seconds: float
) -> tuple[float, float, int, int]:
    """After a line on stdin, ``hz`` messages a second for ``seconds``, until the last has gone:
    the CPU and wall seconds, the messages sent and none lost (nothing is acknowledged)."""
    sys.stdin.readline()
    cpu, wall = cpu_s(), time.perf_counter()
    sent = round(seconds * hz)
    base = publisher.stats.sent
    for sequence in range(1, sent + 1):
        delay = wall + (sequence - 1) / hz - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        publisher.publish(stamp(sequence))
    wait_for(
        lambda: publisher.stats.sent >= base + sent or None,
        5.0,
        None,
        "for the last message to go",
    )
    return cpu_s() - cpu, time.perf_counter() - wall, sent, 0
