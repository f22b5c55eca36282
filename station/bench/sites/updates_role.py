"""The ``updates`` child role: Site A's work per update in a process of its own, for part 3:
light a bracket, encode it and publish it to one subscriber that acknowledges it; then publish a
ready lighting alone. It writes each part's median milliseconds and the CPU seconds of each loop."""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Sequence
from typing import Any

from station.bench.sites.plan import BRACKETS, START_TIMEOUT_S, URI
from station.bench.sites.role_io import Acks, Output, acked_publisher
from station.bench.sites.shared import cpu_s, material
from station.core.errors import StationError
from station.core.lighting_message import Origin, encode_lighting, message_bytes
from station.core.products import Lighting
from station.drivers.sources import open_camera
from station.kernels.runtime import runtime
from station.loop.config import load_config
from station.loop.pipeline import Pipeline
from station.loop.settings import Settings
from station.loop.sites.keys import PublisherKeys
from station.loop.sites.publisher import LightingPublisher

__all__ = ["updates_role"]


class _Sender:
    """Site A's sending end in this role: encode a lighting, publish it and wait for its
    acknowledgement, counting those lost."""

    def __init__(self, publisher: LightingPublisher, acks: Acks, settings: Settings) -> None:
        self.publisher, self.acks, self.settings = publisher, acks, settings
        self.material = material(settings)
        self.lost = 0

    def encode(self, lighting: Lighting, sequence: int) -> list[Any]:
        origin = Origin("bench", "bench-updates", sequence, time.time())
        return encode_lighting(lighting, origin, material=self.material, payload=self.settings.sites.payload)

    def send(self, frames: list[Any], sequence: int) -> None:
        self.publisher.publish(frames)
        self.lost += not self.acks.wait(sequence, 5.0)


def updates_role(options: dict[str, Any], stop: threading.Event) -> None:
    """Site A's work per update in a process of its own: light a bracket (merge → specular),
    encode it and publish it to one subscriber, waiting for its acknowledgement; then encode
    and publish a ready lighting alone. Each part's milliseconds and the CPU seconds of each loop."""
    settings = load_config(options["config"])
    keys = PublisherKeys.load(options["keys"])
    with open_camera(URI) as camera:
        brackets = [camera.capture_bracket() for _ in range(BRACKETS)]
        pipeline = Pipeline(camera.factory_calibration(), settings)
    out = Output()
    with acked_publisher(settings.sites, keys, out) as (publisher, acks):
        sender = _Sender(publisher, acks, settings)
        for bracket in brackets[:2]:  # warm-up: the OpenCL builds and first touches
            lighting = pipeline.light(bracket, time.time())
        publisher.publish(sender.encode(lighting, 0))
        if not acks.wait(0, START_TIMEOUT_S):
            raise StationError("the subscriber never acknowledged the first message")
        count = options["count"]
        full, lighting = _full_updates(pipeline, brackets, sender, count, lighting)
        only, size = _ready_publishes(sender, lighting, range(count + 1, 3 * count + 1))
        out.write(
            "result",
            **_loop_fields("full", full, count),
            **_loop_fields("only", only, 2 * count),
            lost=sender.lost,
            bytes=size,
            stages=pipeline.times.medians(),
            device=runtime(settings.kernels.device).device.describe(),
        )


_Loop = tuple[dict[str, list[float]], float, float]
"""One timed loop: each part's milliseconds per update, then its CPU and wall seconds."""


def _full_updates(
    pipeline: Pipeline, brackets: Sequence[Any], sender: _Sender, count: int, lighting: Lighting
) -> tuple[_Loop, Lighting]:
    """``count`` full updates, light + encode + publish, timed; and the last lighting made."""
    full: dict[str, list[float]] = {"light": [], "encode": [], "send": [], "total": []}
    cpu, wall = cpu_s(), time.perf_counter()
    for sequence in range(1, count + 1):
        begin = time.perf_counter()
        lighting = pipeline.light(brackets[sequence % BRACKETS], time.time())
        lit = time.perf_counter()
        frames = sender.encode(lighting, sequence)
        encoded = time.perf_counter()
        sender.send(frames, sequence)
        done = time.perf_counter()
        for name, ms in zip(full, (lit - begin, encoded - lit, done - encoded, done - begin), strict=True):
            full[name].append(ms * 1e3)
    return (full, cpu_s() - cpu, time.perf_counter() - wall), lighting


def _ready_publishes(sender: _Sender, lighting: Lighting, sequences: range) -> tuple[_Loop, int]:
    """A ready ``lighting`` encoded and published once per sequence, timed; and the last
    message's bytes."""
    only: dict[str, list[float]] = {"encode": [], "send": [], "total": []}
    cpu, wall = cpu_s(), time.perf_counter()
    for sequence in sequences:
        begin = time.perf_counter()
        frames = sender.encode(lighting, sequence)
        encoded = time.perf_counter()
        sender.send(frames, sequence)
        done = time.perf_counter()
        for name, ms in zip(only, (encoded - begin, done - encoded, done - begin), strict=True):
            only[name].append(ms * 1e3)
    return (only, cpu_s() - cpu, time.perf_counter() - wall), message_bytes(frames)


def _loop_fields(name: str, loop: _Loop, count: int) -> dict[str, Any]:
    """A loop's figures as the result record's fields ``NAME``, ``NAME_cpu``, ``NAME_wall`` and
    ``NAME_count``: the median milliseconds of each part, the CPU and wall seconds, the updates."""
    ms, cpu, wall = loop
    return {
        name: {part: statistics.median(values) for part, values in ms.items()},
        f"{name}_cpu": cpu,
        f"{name}_wall": wall,
        f"{name}_count": count,
    }
