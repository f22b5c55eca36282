"""A scripted Site A for the two-process tests: a real :class:`LightingPublisher` in a process of
its own that publishes the messages its stdin names, good or malformed.

    python -m tests.loop.sites.peer --bind tcp://127.0.0.1:0 [--keys DIR] [--seed N] ...

It prints ``publishing on ADDRESS`` once it listens, then reads one message name a line
(:data:`MESSAGES`), publishes it and prints ``sent NAME``; at the end of its stdin it prints
``stats {json}`` (the publisher's counts) and exits. Only ``good`` is kept for late joiners, as
``station publish`` keeps only lightings. The test process imports :func:`good_lighting` and
:func:`origin` to rebuild, from the same seed, what this process sent.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np

from station.core.envmap import latlong_solid_angles
from station.core.lighting_message import Origin, encode_confirm, encode_lighting
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import EnvironmentMap, Lighting, SpecularMap
from station.lighting.irradiance import IRRADIANCE_ROWS
from station.loop.settings import SitesSettings
from station.loop.sites.keys import PublisherKeys
from station.loop.sites.publisher import LightingPublisher

__all__ = ["MATERIAL", "MESSAGES", "SESSION", "good_lighting", "main", "message", "origin"]

SESSION = "peer-session"
MATERIAL = {**asdict(Material()), "diffuse": "irradiance", "specular": "prefiltered"}
"""What a Site B with the default [material] shades, so it warns of no other material."""
OVERSIZED_HEIGHT = 64
"""A lighting of this map height is ~135 kB (float16), each frame under 50 kB: over a Site B's
``max_message_bytes = 65536`` as a whole, so the codec's size check refuses it (a single frame
over the limit would make libzmq drop the connection instead, and nothing would be counted).
The good lighting is ~31 kB."""


def good_lighting(
    seed: int = 0, height: int = 8, count: int = 5, irradiance_rows: int = IRRADIANCE_ROWS
) -> Lighting:
    """A lighting of seeded random values carrying every array a message can carry (the
    irradiance map at the size Site A's prefilter makes it, whatever the environment's)."""
    rng = np.random.default_rng(seed)
    width = 2 * height
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    lights = LightSet(
        directions,
        rng.uniform(0.1, 2.0, (count, 3)),
        rng.uniform(0.001, 0.1, count),
        rng.uniform(0.0, 0.3, 3),
        sequence=3,
        sampled=count + 2,
        sh9=rng.normal(size=(9, 3)),
        irradiance=rng.uniform(0.0, 5.0, (irradiance_rows, 2 * irradiance_rows, 3)).astype(np.float32),
    )
    radiance = rng.uniform(0.01, 4.0, (height, width, 3)).astype(np.float32)
    radiance[0, 0] = 3.0e4  # a sun: the float16 scale has work to do
    valid = rng.random((height, width)) > 0.1
    env = EnvironmentMap(radiance, valid, latlong_solid_angles(width, height), 3)
    specular = SpecularMap(
        rng.uniform(0.0, 3.0, (height, width, 3)).astype(np.float32), Material().shininess, 3
    )
    return Lighting(hdr=None, env=env, lights=lights, specular=specular, captured_s=1.7e9 + seed)


def origin(sequence: int, seed: int = 0) -> Origin:
    return Origin("peer", SESSION, sequence, 1.7e9 + seed, "calib-peer", "ok", (0.001, 0.01))


def _encode(lighting: Lighting, sequence: int, options: argparse.Namespace) -> list[Any]:
    return encode_lighting(
        lighting, origin(sequence, options.seed), material=MATERIAL, maps_dtype=options.maps_dtype
    )


def _header(frames: list[Any], **fields: Any) -> list[Any]:
    header = json.loads(bytes(memoryview(frames[0])))
    header.update(fields)
    return [json.dumps(header).encode(), *frames[1:]]


def _power(value: float) -> Callable[[argparse.Namespace], list[Any]]:
    """A lighting whose first light's red power is ``value``, the frame changed after encoding
    (``LightSet`` itself refuses such a power)."""

    def make(options: argparse.Namespace) -> list[Any]:
        frames = _encode(good_lighting(options.seed, options.height), options.sequence + 1, options)
        names = [entry["name"] for entry in json.loads(frames[0])["arrays"]]
        index = names.index("power_rgb") + 1
        power = np.array(frames[index], dtype=np.float64, copy=True)
        power[0, 0] = value
        frames[index] = power
        return frames

    return make


def _truncated(options: argparse.Namespace) -> list[Any]:
    frames = _encode(good_lighting(options.seed, options.height), options.sequence + 1, options)
    names = [entry["name"] for entry in json.loads(frames[0])["arrays"]]
    index = names.index("env_radiance") + 1
    frames[index] = bytes(memoryview(frames[index]).cast("B"))[:-10]
    return frames


MESSAGES: dict[str, Callable[[argparse.Namespace], list[Any]]] = {
    "good": lambda o: _encode(good_lighting(o.seed, o.height), o.sequence, o),
    "confirm": lambda o: encode_confirm(origin(o.sequence, o.seed)),
    "bad-format": lambda o: _header(
        _encode(good_lighting(o.seed, o.height), o.sequence + 1, o), format="other-lighting"
    ),
    "bad-version": lambda o: _header(_encode(good_lighting(o.seed, o.height), o.sequence + 1, o), version=99),
    "truncated": _truncated,
    "nan-power": _power(float("nan")),
    "negative-power": _power(-1.0),
    "oversized": lambda o: _encode(good_lighting(o.seed, OVERSIZED_HEIGHT), o.sequence + 1, o),
    "old-sequence": lambda o: _encode(good_lighting(o.seed + 1, o.height), o.sequence - 1, o),
    "odd-irradiance": lambda o: _encode(
        good_lighting(o.seed + 2, o.height, irradiance_rows=o.height), o.sequence + 1, o
    ),
}
"""Each message by name: ``good`` (sequence ``--sequence``), its ``confirm``, one of each kind
a Site B must drop (each newer than ``good`` but ``old-sequence``), and ``odd-irradiance``, a
well-formed lighting whose irradiance map is not the size Site B's relight kernel takes."""


def message(name: str, options: argparse.Namespace) -> list[Any]:
    return MESSAGES[name](options)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--bind", default="tcp://127.0.0.1:0")
    parser.add_argument("--keys", help="Site A's key folder (DIR/site-a)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--height", type=int, default=8)
    parser.add_argument("--sequence", type=int, default=5)
    parser.add_argument("--maps-dtype", default="float16", choices=("float16", "float32"))
    options = parser.parse_args(argv)
    keys = PublisherKeys.load(options.keys) if options.keys else None
    with LightingPublisher(options.bind, SitesSettings(), keys) as publisher:
        print(f"publishing on {publisher.address}", flush=True)
        for line in sys.stdin:
            name = line.strip()
            if not name:
                continue
            publisher.publish(message(name, options), keep=name == "good")
            print(f"sent {name}", flush=True)
        stats = publisher.stats
        report = {"sent": stats.sent, "snapshots": stats.snapshots, "refused": stats.refused}
        print(f"stats {json.dumps(report)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
