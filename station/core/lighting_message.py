"""The lighting message: what Site A sends Site B, as the frames of one multipart message.

Frame 0 is a JSON header (``format`` ``station-lighting``, ``version`` 1, ``kind``, the site,
its session and sequence, Site A's capture time, the calibration id, and the name, dtype and
shape of every array frame that follows); each later frame is one C-contiguous array's raw
bytes, sent without copies. Two kinds:

- ``lighting``: a new lighting. The light set (directions, powers, solid angles, ambient,
  and SH9 and the irradiance map where Site A's diffuse path made them) and the environment
  map; with the ``maps`` payload also the prefiltered specular map. The ``env`` payload leaves
  out the irradiance and specular maps, and Site B builds them from the environment
  (:mod:`station.loop.remote_lighting`). Lat-long maps travel as float16 times a power-of-two
  ``scale`` in the header, so a sun 10⁵× the sky neither overflows float16 nor sinks the
  sky into its subnormals; the light set stays float64 (it is small, and bit-exact).
- ``confirm``: header only. Site A's newest bracket gave the same lighting again (the
  pipeline's reuse), so the lighting of ``sequence`` still holds at ``captured``.

:func:`decode` checks everything a peer could get wrong or forge before an array is built
on it: the format, version and kind, every header field's type, the array names the kind
allows, dtypes from a short list, shapes that agree with each other and with each frame's
byte length, the message's total size, then the values (finite, not negative, unit
directions: :class:`~station.core.lightset.LightSet` and
:class:`~station.core.products.EnvironmentMap` refuse the rest). Each refusal is a
:class:`MessageError` whose ``reason`` is one of :data:`REJECT_REASONS`, so a subscriber
can count them. Which sequence numbers are old is the subscriber's to know, not the codec's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeGuard

import numpy as np

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.products import EnvironmentMap, Lighting, SpecularMap

__all__ = [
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
    "decode",
    "encode_confirm",
    "encode_lighting",
    "header_kind",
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
_ARRAYS: dict[str, tuple[tuple[str, ...], bool]] = {
    # name: (dtypes allowed, required in a lighting message)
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
    from, the calibration's id and the probe camera's state."""

    site: str
    session: str
    sequence: int
    captured_s: float
    calibration: str = ""
    camera: str = "ok"
    exposures_s: tuple[float, ...] = ()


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


def header_kind(frame: Any) -> str | None:
    """The kind a message's first frame names, or None when it is not a readable header (a
    cheap look, to skip to the newest lighting of a backlog before decoding it)."""
    try:
        return str(_header(memoryview(frame))["kind"])
    except MessageError:
        return None


def message_bytes(frames: Sequence[Any]) -> int:
    """The bytes a message's frames hold."""
    return sum(memoryview(frame).nbytes for frame in frames)


def decode(frames: Sequence[Any], max_bytes: int = MAX_MESSAGE_BYTES) -> LightingMessage | Confirm:
    """The message in ``frames`` (bytes, or buffers such as ``zmq.Frame.buffer``), or
    :class:`MessageError` saying which check it failed. Arrays are read-only views of the
    frames where their dtype is the one the stages take (the float64 lights)."""
    views = [memoryview(frame) for frame in frames]
    total = sum(view.nbytes for view in views)
    if not views:
        raise MessageError("header", "an empty lighting message (no header frame)")
    if total > max_bytes:
        raise MessageError(
            "size", f"a lighting message of {total / 1e6:.1f} MB, over the {max_bytes / 1e6:.1f} MB allowed"
        )
    header = _header(views[0])
    origin = _origin(header)
    if header["kind"] == "confirm":
        if len(views) != 1:
            raise MessageError("arrays", "a confirm message carries no arrays")
        return Confirm(origin, total)
    arrays = _arrays(header, views[1:])
    try:
        lighting = _lighting(header, arrays, origin)
    except MessageError:
        raise
    except StationError as error:
        raise MessageError("values", f"a lighting message with values that cannot be: {error}") from None
    material = header.get("material")
    payload = header.get("payload")
    if not isinstance(material, dict) or payload not in PAYLOADS:
        raise MessageError("header", "a lighting message's header has no material or payload")
    return LightingMessage(origin, lighting, material, payload, total)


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
    }


def _header(view: memoryview) -> dict[str, Any]:
    if view.nbytes > MAX_HEADER_BYTES:
        raise MessageError("header", f"a lighting header of {view.nbytes} bytes, over {MAX_HEADER_BYTES}")
    try:
        header = json.loads(bytes(view))
    except (ValueError, RecursionError):  # not UTF-8, not JSON, an integer past Python's digit limit
        raise MessageError("header", "a lighting message whose header is not JSON") from None
    if not isinstance(header, dict):
        raise MessageError("header", "a lighting message whose header is not a JSON object")
    if header.get("format") != FORMAT:
        named = str(header.get("format"))[:40]
        raise MessageError("format", f"a message of format {named!r}, not {FORMAT}")
    if header.get("version") != VERSION:
        named = str(header.get("version"))[:20]
        raise MessageError("version", f"a {FORMAT} message of version {named}; this station reads {VERSION}")
    if header.get("kind") not in KINDS:
        raise MessageError("kind", f"a {FORMAT} message of kind {str(header.get('kind'))[:40]!r}")
    return header


def _origin(header: dict[str, Any]) -> Origin:
    site, session, sequence = header.get("site"), header.get("session"), header.get("sequence")
    captured, exposures = header.get("captured"), header.get("exposures_s", [])
    calibration, camera = header.get("calibration", ""), header.get("camera", "ok")
    if not (
        isinstance(site, str)
        and isinstance(session, str)
        and isinstance(sequence, int)
        and not isinstance(sequence, bool)
        and sequence >= 0
        and _finite(captured)
        and isinstance(calibration, str)
        and isinstance(camera, str)
        and isinstance(exposures, list)
        and all(_finite(e) for e in exposures)
    ):
        raise MessageError(
            "header", "a lighting header with a missing or mistyped site, session, sequence or time"
        )
    return Origin(
        site[:200],
        session[:200],
        sequence,
        float(captured),
        calibration[:200],
        camera[:40],
        tuple(float(e) for e in exposures),
    )


def _arrays(header: dict[str, Any], views: list[memoryview]) -> dict[str, np.ndarray]:
    """The array frames, by name, after their listing checks out against the frames."""
    listing = header.get("arrays")
    if not isinstance(listing, list) or len(listing) != len(views):
        listed = len(listing) if isinstance(listing, list) else "no"
        raise MessageError("arrays", f"a lighting message lists {listed} arrays but holds {len(views)}")
    arrays: dict[str, np.ndarray] = {}
    for entry, view in zip(listing, views, strict=True):
        name, dtype, shape, scale = _entry(entry)
        if name in arrays:
            raise MessageError("arrays", f"a lighting message holds {name} twice")
        expected = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
        if view.nbytes != expected:
            raise MessageError(
                "arrays",
                f"a lighting message's {name} is {view.nbytes} bytes, not the {expected} of its shape",
            )
        array = np.frombuffer(view, dtype=dtype).reshape(shape)
        if scale != 1.0:  # in float64: a scale past float32's range (a map of 1e-40) still applies
            array = (array.astype(np.float64) * scale).astype(np.float32)
        arrays[name] = array
    missing = [name for name, (_, required) in _ARRAYS.items() if required and name not in arrays]
    if missing:
        raise MessageError("arrays", f"a lighting message without {', '.join(missing)}")
    return arrays


def _entry(entry: Any) -> tuple[str, str, tuple[int, ...], float]:
    if not isinstance(entry, dict):
        raise MessageError("arrays", "a lighting message's array listing is not a list of objects")
    name, dtype, shape = entry.get("name"), entry.get("dtype"), entry.get("shape")
    scale = entry.get("scale", 1.0)
    if not isinstance(name, str) or name not in _ARRAYS:
        raise MessageError("arrays", f"a lighting message holds an unknown array {str(name)[:40]!r}")
    if dtype not in _ARRAYS[name][0]:
        raise MessageError("arrays", f"a lighting message's {name} is of dtype {str(dtype)[:20]!r}")
    if not (
        isinstance(shape, list)
        and 1 <= len(shape) <= 3
        and all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n <= 2**20 for n in shape)
    ):
        raise MessageError("arrays", f"a lighting message's {name} has a bad shape")
    if not (_finite(scale) and scale > 0):
        raise MessageError("arrays", f"a lighting message's {name} has a bad scale")
    return name, dtype, tuple(shape), float(scale)


def _lighting(header: dict[str, Any], arrays: dict[str, np.ndarray], origin: Origin) -> Lighting:
    """The lighting the arrays make; StationError (from the products' own checks) when their
    values or shapes cannot be."""
    _check_shapes(arrays)
    radiance = arrays["env_radiance"]
    height, width = radiance.shape[:2]
    valid = arrays["env_valid"]
    if valid.shape != (height, width):
        raise MessageError("arrays", "a lighting message's environment mask is not the map's size")
    info, env_info = _section(header, "lights"), _section(header, "env")
    env = EnvironmentMap(
        np.asarray(radiance, np.float32),
        valid.astype(bool),
        latlong_solid_angles(width, height),
        _count(env_info.get("sequence")),
    )
    lights = LightSet(
        arrays["directions"],
        arrays["power_rgb"],
        arrays["solid_angle_sr"],
        arrays["ambient_rgb"],
        sequence=_count(info.get("sequence")),
        sampled=_count(info.get("sampled")),
        sh9=arrays.get("sh9"),
        irradiance=None if "irradiance" not in arrays else np.asarray(arrays["irradiance"], np.float32),
    )
    specular = None
    if "specular" in arrays:
        described = _section(header, "specular")
        shininess = described.get("shininess")
        if not (_finite(shininess) and shininess >= 0):
            raise MessageError("header", "a lighting message's specular map names no Phong exponent")
        image = np.asarray(arrays["specular"], np.float32)
        if not (np.isfinite(image).all() and (image >= 0).all()):
            raise StationError("the specular map holds NaN, inf or negative radiance")
        specular = SpecularMap(image, float(shininess), _count(described.get("sequence")))
    return Lighting(hdr=None, env=env, lights=lights, specular=specular, captured_s=origin.captured_s)


def _finite(value: Any) -> TypeGuard[int | float]:
    """Whether a JSON value is a finite number (an integer too large for a float is not)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _section(header: dict[str, Any], name: str) -> dict[str, Any]:
    """A header's sub-object (empty where it is missing or not an object)."""
    value = header.get(name)
    return value if isinstance(value, dict) else {}


def _check_shapes(arrays: dict[str, np.ndarray]) -> None:
    """Refuse arrays whose shapes disagree (reason ``arrays``) before the products see them."""
    count = len(arrays["directions"])
    wanted = {"directions": (count, 3), "power_rgb": (count, 3), "solid_angle_sr": (count,)}
    wanted.update(ambient_rgb=(3,), sh9=(9, 3))
    for name, shape in wanted.items():
        if name in arrays and arrays[name].shape != shape:
            raise MessageError("arrays", f"a lighting message's {name} is of shape {arrays[name].shape}")
    for name in ("env_radiance", "irradiance", "specular"):
        shape = arrays[name].shape if name in arrays else (2, 4, 3)
        if not (len(shape) == 3 and shape[0] >= 2 and shape[1:] == (2 * shape[0], 3)):
            raise MessageError("arrays", f"a lighting message's {name} is not a 2:1 map but {shape}")


def _count(value: Any) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else 0
