"""Reading a lighting message (:mod:`station.core.lighting_message`): every check a peer could
fail or a forger try, before an array is built on the frames.

:func:`decode` checks the format, version and kind, every header field's type, the array names
the kind allows, dtypes from a short list, shapes that agree with each other and with each
frame's byte length, the message's total size, then the values (finite, not negative, unit
directions: :class:`~station.core.lightset.LightSet` and
:class:`~station.core.products.EnvironmentMap` refuse the rest). Each refusal is a
:class:`~station.core.lighting_message.MessageError` whose ``reason`` is one of
:data:`~station.core.lighting_message.REJECT_REASONS`, so a subscriber can count them. Which
sequence numbers are old is the subscriber's to know, not the decoder's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any, TypeGuard

import numpy as np

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.lighting_message import (
    ARRAYS,
    FORMAT,
    KINDS,
    MAX_HEADER_BYTES,
    MAX_MESSAGE_BYTES,
    PAYLOADS,
    VERSION,
    Confirm,
    LightingMessage,
    MessageError,
    Origin,
)
from station.core.lightset import MAX_LIGHTS, LightSet
from station.core.products import EnvironmentMap, Lighting, SpecularMap

__all__ = ["decode", "header_kind", "read_header"]


def decode(frames: Sequence[Any], max_bytes: int = MAX_MESSAGE_BYTES) -> LightingMessage | Confirm:
    """The message in ``frames`` (bytes, or buffers such as ``zmq.Frame.buffer``), or
    :class:`MessageError` saying which check it failed. Arrays are read-only views of the
    frames where their dtype is the one the stages take (the float64 lights)."""
    views = [memoryview(frame) for frame in frames]
    total = sum(view.nbytes for view in views)
    if not views:
        raise MessageError("header", "an empty lighting message (no header frame)")
    if total > max_bytes:
        raise MessageError("size", f"a lighting message of {total} bytes, over the {max_bytes} allowed")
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


def header_kind(frame: Any) -> str | None:
    """The kind a message's first frame names, or None when it is not a readable header (a
    cheap look, to skip to the newest lighting of a backlog before decoding it)."""
    try:
        return str(read_header(frame)["kind"])
    except MessageError:
        return None


def read_header(frame: Any) -> dict[str, Any]:
    """A message's first frame as its header's fields, once its size, JSON, format, version and
    kind check out (:class:`MessageError` otherwise); the other fields are :func:`decode`'s."""
    return _header(memoryview(frame))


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
        raise MessageError(
            "version", f"a {FORMAT} message of version {named!r}; this station reads {VERSION}"
        )
    if header.get("kind") not in KINDS:
        raise MessageError("kind", f"a {FORMAT} message of kind {str(header.get('kind'))[:40]!r}")
    return header


def _origin(header: dict[str, Any]) -> Origin:
    site, session, sequence = header.get("site"), header.get("session"), header.get("sequence")
    captured, exposures = header.get("captured"), header.get("exposures_s", [])
    calibration, camera = header.get("calibration", ""), header.get("camera", "ok")
    interval = header.get("interval_s", 0.0)
    if not (
        isinstance(site, str)
        and isinstance(session, str)
        and isinstance(sequence, int)
        and not isinstance(sequence, bool)
        and sequence >= 0
        and _finite(captured)
        and isinstance(calibration, str)
        and isinstance(camera, str)
        and all(text.isprintable() for text in (site, session, calibration, camera))  # terminals, logs
        and isinstance(exposures, list)
        and all(_finite(e) for e in exposures)
        and _finite(interval)
        and interval >= 0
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
        float(interval),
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
    missing = [name for name, (_, required) in ARRAYS.items() if required and name not in arrays]
    if missing:
        raise MessageError("arrays", f"a lighting message without {', '.join(missing)}")
    return arrays


def _entry(entry: Any) -> tuple[str, str, tuple[int, ...], float]:
    if not isinstance(entry, dict):
        raise MessageError("arrays", "a lighting message's array listing is not a list of objects")
    name, dtype, shape = entry.get("name"), entry.get("dtype"), entry.get("shape")
    scale = entry.get("scale", 1.0)
    if not isinstance(name, str) or name not in ARRAYS:
        raise MessageError("arrays", f"a lighting message holds an unknown array {str(name)[:40]!r}")
    if dtype not in ARRAYS[name][0]:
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
    if count > MAX_LIGHTS:  # eq. 4 costs pixels × lights: a peer may not set Site B's frame time
        raise MessageError("arrays", f"a lighting message of {count} lights, over the {MAX_LIGHTS} allowed")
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
