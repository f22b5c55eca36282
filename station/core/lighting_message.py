"""The lighting message: what Site A sends Site B, as the frames of one multipart message.

Frame 0 is a JSON header (``format`` ``station-lighting``, ``version`` 1, ``kind``, the site,
its session and sequence, Site A's capture time, the calibration id, and the name, dtype and
shape of every array frame that follows); each later frame is one C-contiguous array's raw
bytes, sent without copies. Two kinds:

- ``lighting``: a new lighting. The light set (directions, powers, solid angles, ambient,
  and SH9 and the irradiance map where Site A's diffuse path made them) and the environment
  map; with the ``maps`` payload also the prefiltered specular map. The ``env`` payload leaves
  out the irradiance and specular maps, and Site B builds them from the environment
  (:mod:`station.loop.sites.remote_worker`). Lat-long maps travel as float16 times a power-of-two
  ``scale`` in the header, so a sun 10⁵× the sky neither overflows float16 nor sinks the
  sky into its subnormals; the light set stays float64 (it is small, and bit-exact).
- ``confirm``: header only. Site A's newest bracket gave the same lighting again (the
  pipeline's reuse), so the lighting of ``sequence`` still holds at ``captured``.

This module writes messages; :mod:`station.core.lighting_decode` reads them, checking
everything a peer could get wrong or forge, and refuses with a :class:`MessageError` whose
``reason`` is one of :data:`REJECT_REASONS`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from station.core.errors import StationError
from station.core.products import Lighting

__all__ = [
    "ARRAYS",
    "FORMAT",
    "KINDS",
    "MAX_HEADER_BYTES",
    "MAX_MESSAGE_BYTES",
    "PAYLOADS",
    "REJECT_REASONS",
    "VERSION",
    "Confirm",
    "LightingMessage",
    "MessageError",
    "Origin",
    "encode_confirm",
    "encode_lighting",
    "message_bytes",
]

FORMAT = "station-lighting"
VERSION = 1
KINDS = ("lighting", "confirm")
PAYLOADS = ("maps", "env")
"""``maps``: Site B receives every map it shades with. ``env``: the environment only, and
Site B prefilters it itself (fewer bytes, more work on Site B's core)."""
MAX_HEADER_BYTES = 64 * 2**10
"""The largest header a subscriber parses (a header lists a dozen arrays in ~1 kB)."""
MAX_MESSAGE_BYTES = 64 * 2**20
"""The largest message a subscriber takes (its default ``max_message_bytes``): a 4096×2048
float16 environment with its maps is ~60 MB; the default 360×180 one ~0.5 MB."""
REJECT_REASONS = ("header", "format", "version", "kind", "arrays", "size", "values", "sequence")
"""Why a message was dropped: an unreadable header, another format, another version, an unknown
kind, missing or mismatched arrays, too large, values that cannot be (NaN, inf, negative
power), an old sequence number."""

_LIGHT_DTYPES = ("<f8", "<f4")
_MAP_DTYPES = ("<f2", "<f4")
ARRAYS: dict[str, tuple[tuple[str, ...], bool]] = {
    "directions": (_LIGHT_DTYPES, True),
    "power_rgb": (_LIGHT_DTYPES, True),
    "solid_angle_sr": (_LIGHT_DTYPES, True),
    "ambient_rgb": (_LIGHT_DTYPES, True),
    "sh9": (_LIGHT_DTYPES, False),
    "irradiance": (_MAP_DTYPES, False),
    "env_radiance": (_MAP_DTYPES, True),
    "env_valid": (("|u1",), True),
    "specular": (_MAP_DTYPES, False),
}
"""The arrays a lighting message may hold: name → (the dtypes allowed, whether it is required)."""
FLOAT16_TOP = 2.0**15
"""A float16 map is scaled so its largest value lands at or under this (float16 ends at 65504)."""


class MessageError(StationError):
    """A message that is not a lighting this station can use; ``reason`` says which check."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class Origin:
    """Where and when a message was made: Site A's name and session (one per start), the
    sequence within that session, the capture time (epoch seconds) of the bracket it came
    from, the calibration's id, the probe camera's state, the bracket's exposures and Site A's
    shortest time between brackets."""

    site: str
    session: str
    sequence: int
    captured_s: float
    calibration: str = ""
    camera: str = "ok"
    exposures_s: tuple[float, ...] = ()
    interval_s: float = 0.0
    """Site A's shortest time between brackets, so Site B knows how long a silence is normal."""


@dataclass(frozen=True)
class LightingMessage:
    """A decoded ``lighting`` message: its origin, the lighting (no HDR probe: that stays at
    Site A), the material Site A culled and prefiltered for, and the message's size."""

    origin: Origin
    lighting: Lighting
    material: dict[str, Any]
    payload: str
    nbytes: int


@dataclass(frozen=True)
class Confirm:
    """A decoded ``confirm`` message: the lighting of ``origin.sequence`` still holds."""

    origin: Origin
    nbytes: int


def encode_lighting(
    lighting: Lighting,
    origin: Origin,
    *,
    material: dict[str, Any] | None = None,
    payload: str = "maps",
    maps_dtype: str = "float16",
) -> list[bytes | np.ndarray]:
    """The frames of one ``lighting`` message: the header, then the arrays (views where the
    dtype is already right, so the socket sends them without a copy)."""
    if payload not in PAYLOADS:
        raise StationError(f"payload {payload!r} is not one of {', '.join(PAYLOADS)}")
    if maps_dtype not in ("float16", "float32"):
        raise StationError(f"maps_dtype {maps_dtype!r} must be float16 or float32")
    lights, env = lighting.lights, lighting.env
    arrays: dict[str, tuple[np.ndarray, float]] = {
        "directions": (lights.directions, 1.0),
        "power_rgb": (lights.power_rgb, 1.0),
        "solid_angle_sr": (lights.solid_angle_sr, 1.0),
        "ambient_rgb": (lights.ambient_rgb, 1.0),
    }
    if lights.sh9 is not None:
        arrays["sh9"] = (lights.sh9, 1.0)
    maps = {"env_radiance": env.radiance}
    if payload == "maps":
        if lights.irradiance is not None:
            maps["irradiance"] = lights.irradiance
        if lighting.specular is not None:
            maps["specular"] = lighting.specular.radiance
    for name, image in maps.items():
        arrays[name] = _map_frame(image, maps_dtype)
    arrays["env_valid"] = (env.valid.astype(np.uint8, copy=False), 1.0)
    listing = []
    frames: list[bytes | np.ndarray] = []
    for name, (array, scale) in arrays.items():
        array = np.ascontiguousarray(array)
        listing.append({"name": name, "dtype": array.dtype.str, "shape": list(array.shape), "scale": scale})
        frames.append(array)
    header = {
        **_origin_fields(origin, "lighting"),
        "payload": payload,
        "material": material or {},
        "lights": {"sampled": lights.sampled, "sequence": lights.sequence},
        "env": {"sequence": env.sequence},
        "specular": None
        if lighting.specular is None or "specular" not in maps
        else {"shininess": lighting.specular.shininess, "sequence": lighting.specular.sequence},
        "arrays": listing,
    }
    return [json.dumps(header).encode(), *frames]


def encode_confirm(origin: Origin) -> list[bytes]:
    """The one frame of a ``confirm`` message."""
    return [json.dumps(_origin_fields(origin, "confirm")).encode()]


def message_bytes(frames: Sequence[Any]) -> int:
    """The bytes a message's frames hold."""
    return sum(memoryview(frame).nbytes for frame in frames)


def _map_frame(image: np.ndarray, dtype: str) -> tuple[np.ndarray, float]:
    """A lat-long map as sent, and the scale to multiply it by on arrival."""
    if dtype == "float32":
        return np.asarray(image, np.float32), 1.0
    top = float(np.max(image)) if image.size else 0.0
    if not math.isfinite(top):
        raise StationError("a lighting map holds NaN or inf; it cannot be sent")
    exponent = math.ceil(math.log2(top / FLOAT16_TOP)) if top > 0 else 0
    return np.ldexp(np.asarray(image, np.float32), -exponent).astype(np.float16), 2.0**exponent


def _origin_fields(origin: Origin, kind: str) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "site": origin.site,
        "session": origin.session,
        "sequence": origin.sequence,
        "captured": origin.captured_s,
        "calibration": origin.calibration,
        "camera": origin.camera,
        "exposures_s": list(origin.exposures_s),
        "interval_s": origin.interval_s,
    }
