"""Part 2 of ``station bench sites``: the bytes per update of the fixture's real lighting for
each payload and maps dtype, with the encode and decode times and the work Site B adds where
the message lacks maps (:class:`~station.loop.sites.remote_worker.LightingCompletion`)."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from functools import partial
from typing import Any

from station.bench.common import print_table
from station.bench.sites.plan import URI
from station.bench.sites.shared import material, note
from station.core.errors import StationError
from station.core.lighting_decode import decode
from station.core.lighting_message import PAYLOADS, LightingMessage, Origin, encode_lighting, message_bytes
from station.core.products import Lighting
from station.core.timing import median_ms
from station.drivers.sources import open_camera
from station.kernels.runtime import runtime
from station.loop.pipeline import Pipeline
from station.loop.settings import Settings
from station.loop.sites.remote_worker import LightingCompletion

__all__ = ["MAP_NAMES", "bytes_per_update", "bytes_rows", "bytes_table", "fixture_lighting"]


def fixture_lighting(settings: Settings) -> Lighting:
    """The bundled fixture's lighting as Site A makes it: its camera's calibration, one bracket."""
    with open_camera(URI) as camera:
        pipeline = Pipeline(camera.factory_calibration(), settings)
        return pipeline.light(camera.capture_bracket(), time.time())


MAP_NAMES = {"env_radiance": "env", "irradiance": "irradiance", "specular": "specular"}
"""The lat-long maps a lighting message may carry, by their array names."""


def bytes_per_update(lighting: Lighting, settings: Settings, repeats: int = 20) -> list[dict[str, Any]]:
    """For each payload and maps dtype: the message's bytes and maps, the encode and decode
    milliseconds (medians of ``repeats``, :func:`~station.core.timing.median_ms`), and the
    milliseconds Site B then spends completing it (None where the message holds every map)."""
    origin = Origin("bench", "bench", 1, time.time())
    completion = LightingCompletion(settings)
    rows = []
    for payload in PAYLOADS:
        for dtype in ("float16", "float32"):
            encode = partial(
                encode_lighting,
                lighting,
                origin,
                material=material(settings),
                payload=payload,
                maps_dtype=dtype,
            )
            frames = encode()
            received = [f if isinstance(f, bytes) else f.tobytes() for f in frames]  # as a socket delivers
            message = decode(received)
            if not isinstance(message, LightingMessage):
                raise StationError("the fixture's lighting was encoded as something else than a lighting")
            header = json.loads(received[0])
            complete_ms = None
            if completion.missing(message.lighting):
                complete_ms = median_ms(partial(completion, message.lighting), repeats)
            rows.append(
                {
                    "payload": payload,
                    "maps_dtype": dtype,
                    "bytes": message_bytes(frames),
                    "maps": [a["name"] for a in header["arrays"] if a["name"] in MAP_NAMES],
                    "encode_ms": median_ms(encode, repeats),
                    "decode_ms": median_ms(partial(decode, received), repeats),
                    "complete_ms": complete_ms,
                }
            )
    return rows


def bytes_rows(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """:func:`bytes_per_update` as the cells of its table (blank: nothing to do)."""
    base = rows[0]["bytes"]
    cells = []
    for row in rows:
        maps = ", ".join(MAP_NAMES[name] for name in row["maps"])
        complete = row["complete_ms"]
        site_b = row["decode_ms"] + (complete or 0.0)
        cells.append(
            [
                row["payload"],
                row["maps_dtype"],
                maps,
                f"{row['bytes'] / 1e3:.1f}",
                f"{100 * row['bytes'] / base:.0f}%",
                f"{row['encode_ms']:.2f}",
                f"{row['decode_ms']:.2f}",
                "" if complete is None else f"{complete:.2f}",
                f"{site_b:.2f}",
            ]
        )
    return cells


def bytes_table(lighting: Lighting, settings: Settings) -> None:
    """Part 2's table, :func:`bytes_rows` of ``lighting``, and its note."""
    print_table(
        "2. Bytes per update of the fixture's lighting (360×180 maps, 128 median-cut lights), "
        f"medians of 20; OpenCL here: {runtime(settings.kernels.device).device.describe()}",
        (
            "payload",
            "maps dtype",
            "maps",
            "kB",
            "of maps/f16",
            "encode ms",
            "decode ms",
            "complete ms",
            "Site B ms",
        ),
        bytes_rows(bytes_per_update(lighting, settings)),
    )
    note(
        "maps: the maps the message carries beside the light set (float64, bit-exact). complete: what "
        "Site B builds from the received environment before it can shade (LightingCompletion: the "
        "irradiance and prefiltered specular maps), blank where the message holds them. Site B ms: "
        "decode + complete per update, on Site B's lighting thread (not its shading thread)."
    )
