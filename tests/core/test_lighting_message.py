"""The lighting message Site A sends Site B: a bit-exact round trip, float16 maps within 2⁻¹¹
(a sun 10⁵× the sky included), and every message a peer could get wrong or forge refused with
the reason a subscriber counts."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.lighting_decode import decode, header_kind
from station.core.lighting_message import (
    MAX_HEADER_BYTES,
    Confirm,
    LightingMessage,
    MessageError,
    Origin,
    encode_confirm,
    encode_lighting,
    message_bytes,
)
from station.core.lightset import MAX_LIGHTS, LightSet
from station.core.products import EnvironmentMap, Lighting, SpecularMap

ORIGIN = Origin("site-a", "session-1", 4, 1.7e9, "calib-0123", "ok", (0.001, 0.01, 0.1))
LIGHT_ARRAYS = ("directions", "power_rgb", "solid_angle_sr", "ambient_rgb", "sh9")
HALF_ULP = 2.0**-11


def _env(radiance: np.ndarray, valid: np.ndarray | None = None, sequence: int = 7) -> EnvironmentMap:
    height, width = radiance.shape[:2]
    valid = np.ones((height, width), bool) if valid is None else valid
    return EnvironmentMap(radiance, valid, latlong_solid_angles(width, height), sequence)


def _lighting(count: int = 5, *, seed: int = 0, height: int = 16) -> Lighting:
    """A lighting with every array a message can carry, of random values."""
    rng = np.random.default_rng(seed)
    radiance = rng.uniform(0.01, 4.0, (height, 2 * height, 3)).astype(np.float32)
    valid = rng.random((height, 2 * height)) > 0.2
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    lights = LightSet(
        directions,
        rng.uniform(0.0, 2.0, (count, 3)),
        rng.uniform(0.0, 0.1, count),
        np.array([0.1, 0.2, 0.3]),
        sequence=7,
        sampled=count + 3,
        sh9=rng.normal(size=(9, 3)),
        irradiance=rng.uniform(0.0, 5.0, (8, 16, 3)).astype(np.float32),
    )
    specular = SpecularMap(rng.uniform(0.0, 3.0, (8, 16, 3)).astype(np.float32), 20.0, 7)
    return Lighting(hdr=None, env=_env(radiance, valid), lights=lights, specular=specular)


def _bytes(frames: list[Any]) -> list[bytes]:
    """The frames as a socket delivers them: bytes."""
    return [bytes(memoryview(frame)) for frame in frames]


def _header(frames: list[Any]) -> dict[str, Any]:
    return json.loads(bytes(memoryview(frames[0])))


def _with_header(frames: list[Any], change: Callable[[dict[str, Any]], None]) -> list[Any]:
    """``frames`` with the header changed by ``change``."""
    header = _header(frames)
    change(header)
    return [json.dumps(header).encode(), *frames[1:]]


def _index(frames: list[Any], name: str) -> int:
    """The frame index (1-based, after the header) of array ``name``."""
    names = [entry["name"] for entry in _header(frames)["arrays"]]
    return names.index(name) + 1


def _replace_array(frames: list[Any], name: str, array: np.ndarray) -> list[Any]:
    """``frames`` with array ``name`` replaced by ``array`` (its listing updated to match)."""
    index = _index(frames, name)

    def change(header: dict[str, Any]) -> None:
        entry = header["arrays"][index - 1]
        entry["dtype"], entry["shape"] = array.dtype.str, list(array.shape)

    changed = _with_header(frames, change)
    changed[index] = np.ascontiguousarray(array)
    return changed


def _entry(array: str, **fields: Any) -> Callable[[dict[str, Any]], None]:
    """A header change setting ``fields`` on the listing of ``array``."""

    def change(header: dict[str, Any]) -> None:
        (entry,) = [entry for entry in header["arrays"] if entry["name"] == array]
        entry.update(fields)

    return change


def _field(**fields: Any) -> Callable[[dict[str, Any]], None]:
    return lambda header: header.update(fields)


@pytest.mark.parametrize("payload", ["maps", "env"])
def test_a_float32_lighting_round_trips_bit_for_bit(payload):
    lighting = _lighting()
    frames = encode_lighting(lighting, ORIGIN, material={"ks": 0.05}, payload=payload, maps_dtype="float32")
    message = decode(_bytes(frames))
    assert isinstance(message, LightingMessage)
    assert message.origin == ORIGIN and message.payload == payload and message.material == {"ks": 0.05}
    assert message.nbytes == message_bytes(frames)
    got, sent = message.lighting, lighting
    for name in LIGHT_ARRAYS:
        ours, theirs = getattr(got.lights, name), getattr(sent.lights, name)
        assert theirs.dtype == ours.dtype and np.array_equal(ours, theirs), name
    assert got.lights.sequence == sent.lights.sequence and got.lights.sampled == sent.lights.sampled
    assert got.env.radiance.dtype == np.float32 and np.array_equal(got.env.radiance, sent.env.radiance)
    assert np.array_equal(got.env.valid, sent.env.valid) and got.env.valid.dtype == bool
    assert np.array_equal(got.env.solid_angle_sr, sent.env.solid_angle_sr)
    assert got.env.sequence == sent.env.sequence and got.captured_s == ORIGIN.captured_s and got.hdr is None
    if payload == "maps":
        assert np.array_equal(got.lights.irradiance, sent.lights.irradiance)
        assert got.lights.irradiance.dtype == np.float32
        assert np.array_equal(got.specular.radiance, sent.specular.radiance)
        assert got.specular.shininess == 20.0 and got.specular.sequence == 7
    else:
        assert got.lights.irradiance is None and got.specular is None
        names = {entry["name"] for entry in _header(frames)["arrays"]}
        assert not names & {"irradiance", "specular"}


def test_a_decoded_message_takes_buffers_as_the_socket_gives_them():
    frames = encode_lighting(_lighting(), ORIGIN, maps_dtype="float32")
    message = decode([memoryview(frame) for frame in _bytes(frames)])
    assert np.array_equal(message.lighting.env.radiance, _lighting().env.radiance)


def _relative_errors(got: np.ndarray, sent: np.ndarray, floor: float) -> np.ndarray:
    sent = np.asarray(sent, np.float64)
    kept = sent >= floor
    return np.abs(np.asarray(got, np.float64)[kept] - sent[kept]) / sent[kept]


def _stiff_map(top: float, height: int, seed: int) -> np.ndarray:
    """A sky of radiance top·10⁻⁵ (±50%) with one sun texel of ``top``."""
    rng = np.random.default_rng(seed)
    image = (top * 1e-5 * rng.uniform(0.5, 1.0, (height, 2 * height, 3))).astype(np.float32)
    image[height // 4, height // 2] = top
    return image


def _maps(message: LightingMessage) -> list[np.ndarray]:
    """The environment, irradiance and specular maps a message brought."""
    lighting = message.lighting
    return [lighting.env.radiance, lighting.lights.irradiance, lighting.specular.radiance]


def _maps_lighting(env: np.ndarray, irradiance: np.ndarray, specular: np.ndarray) -> Lighting:
    lights = LightSet(np.array([[0.0, 1.0, 0.0]]), np.ones((1, 3)), np.ones(1), irradiance=irradiance)
    return Lighting(hdr=None, env=_env(env), lights=lights, specular=SpecularMap(specular, 20.0))


@pytest.mark.parametrize("top", [1e-6, 1.0, 1e5, 1e9])
def test_float16_maps_keep_every_normal_texel_within_half_an_ulp(top):
    rng = np.random.default_rng(3)
    sent = [
        (top * np.exp(rng.uniform(-30.0, 0.0, (16, 32, 3)))).astype(np.float32),
        (top * rng.uniform(0.0, 1.0, (8, 16, 3))).astype(np.float32),
        (top * rng.uniform(0.0, 1.0, (8, 16, 3)) ** 8).astype(np.float32),
    ]
    for image in sent:
        image.flat[0] = top
    message = decode(_bytes(encode_lighting(_maps_lighting(*sent), ORIGIN, maps_dtype="float16")))
    got = _maps(message)
    for ours, theirs in zip(got, sent, strict=True):
        assert ours.dtype == np.float32 and np.isfinite(ours).all()
        assert _relative_errors(ours, theirs, float(theirs.max()) * 2.0**-14).max() <= HALF_ULP


@pytest.mark.stability
@pytest.mark.parametrize("top", [1e-6, 1e9])
def test_a_sun_1e5_times_the_sky_neither_overflows_nor_sinks_the_sky(top):
    sent = [_stiff_map(top, 16, 1), _stiff_map(top, 8, 2), _stiff_map(top, 8, 3)]
    frames = encode_lighting(_maps_lighting(*sent), ORIGIN, maps_dtype="float16")
    maps_sent = [np.asarray(frame) for frame in frames[1:] if np.asarray(frame).ndim == 3]
    assert {image.dtype for image in maps_sent} == {np.dtype(np.float16)}
    message = decode(_bytes(frames))
    got = _maps(message)
    for ours, theirs in zip(got, sent, strict=True):
        assert np.isfinite(ours).all()
        assert ours.max() == pytest.approx(top, rel=HALF_ULP)
        # Every texel, the sky 10⁵ below the sun included, is a normal float16 after scaling.
        assert _relative_errors(ours, theirs, 0.0).max() <= HALF_ULP


def test_an_ambient_only_light_set_round_trips():
    lights = LightSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.array([0.5, 0.25, 0.125]))
    lighting = Lighting(hdr=None, env=_env(np.ones((8, 16, 3), np.float32)), lights=lights)
    message = decode(_bytes(encode_lighting(lighting, ORIGIN)))
    got = message.lighting.lights
    assert got.count == 0 and got.directions.shape == (0, 3) and got.power_rgb.shape == (0, 3)
    assert np.array_equal(got.ambient_rgb, lights.ambient_rgb) and got.sh9 is None
    assert message.lighting.specular is None and got.irradiance is None


def test_a_confirm_round_trips():
    message = decode(encode_confirm(ORIGIN))
    assert isinstance(message, Confirm) and message.origin == ORIGIN
    assert message.nbytes == message_bytes(encode_confirm(ORIGIN))


def test_header_kind_names_the_kind_of_a_readable_header_only():
    frames = encode_lighting(_lighting(), ORIGIN)
    assert header_kind(frames[0]) == "lighting"
    assert header_kind(encode_confirm(ORIGIN)[0]) == "confirm"
    assert header_kind(memoryview(encode_confirm(ORIGIN)[0])) == "confirm"
    for bad in (
        b"",
        b"\xff\xfe{",
        b"[1, 2]",
        _with_header(frames, _field(format="other"))[0],
        _with_header(frames, _field(version=2))[0],
        _with_header(frames, _field(kind="lights"))[0],
        b" " * (MAX_HEADER_BYTES + 1),
        b"1" * 5000,  # an integer longer than Python converts (ValueError, not JSONDecodeError)
    ):
        assert header_kind(bad) is None, bad[:40]


def _good() -> list[Any]:
    return encode_lighting(_lighting(), ORIGIN, maps_dtype="float16")


def _float32() -> list[Any]:
    return encode_lighting(_lighting(), ORIGIN, maps_dtype="float32")


def _array(frames: list[Any], name: str) -> np.ndarray:
    """A writable copy of array ``name`` as sent."""
    return np.array(frames[_index(frames, name)])


def _poke(name: str, index: tuple[int, ...], value: float, base: Callable[[], list[Any]] = _float32):
    """A message whose array ``name`` holds ``value`` at ``index``."""

    def make() -> list[Any]:
        frames = base()
        array = _array(frames, name)
        array[index] = value
        return _replace_array(frames, name, array)

    return make


def _truncated() -> list[Any]:
    frames = _bytes(_good())
    frames[-1] = frames[-1][:-1]
    return frames


def _without(name: str) -> Callable[[], list[Any]]:
    def make() -> list[Any]:
        frames = _good()
        index = _index(frames, name)
        changed = _with_header(frames, lambda header: header["arrays"].pop(index - 1))
        del changed[index]
        return changed

    return make


def _twice() -> list[Any]:
    frames = _good()
    index = _index(frames, "directions")
    entry = _header(frames)["arrays"][index - 1]
    return [*_with_header(frames, lambda header: header["arrays"].append(entry)), frames[index]]


def _mask_of_another_size() -> list[Any]:
    return _replace_array(_good(), "env_valid", np.ones((8, 16), np.uint8))


def _powers_of_another_count() -> list[Any]:
    frames = _good()
    power = _array(frames, "power_rgb")
    return _replace_array(frames, "power_rgb", np.concatenate([power, power[:1]]))


def _solid_angles_of_another_count() -> list[Any]:
    frames = _good()
    return _replace_array(frames, "solid_angle_sr", _array(frames, "solid_angle_sr")[:-1])


def _environment_not_two_to_one() -> list[Any]:
    frames = _replace_array(_float32(), "env_radiance", np.ones((16, 16, 3), np.float32))
    return _replace_array(frames, "env_valid", np.ones((16, 16), np.uint8))


def _sh9_of_another_shape() -> list[Any]:
    return _replace_array(_good(), "sh9", np.zeros((8, 3)))


def _over_the_header_limit() -> list[Any]:
    return _with_header(_good(), _field(padding="x" * MAX_HEADER_BYTES))


def _set(**fields: Any) -> Callable[[], list[Any]]:
    """A message whose header has ``fields``."""
    return lambda: _with_header(_good(), _field(**fields))


def _set_entry(array: str, **fields: Any) -> Callable[[], list[Any]]:
    """A message whose listing of ``array`` has ``fields``."""
    return lambda: _with_header(_good(), _entry(array, **fields))


MALFORMED: dict[str, tuple[Callable[[], list[Any]], str]] = {
    "no frames": (lambda: [], "header"),
    "a header that is not JSON": (lambda: [b"\xff{not json", *_good()[1:]], "header"),
    "a header that is a JSON list": (lambda: [b"[1, 2, 3]", *_good()[1:]], "header"),
    "another format": (_set(format="station-lights"), "format"),
    "a camera state with terminal escapes": (_set(camera="\x1b[2J\x1b]0;owned\x07"), "header"),
    "a site name with a newline": (_set(site="site-a\nFAKE LOG LINE"), "header"),
    "another version": (_set(version=2), "version"),
    "an unknown kind": (_set(kind="snapshot"), "kind"),
    "fewer frames than listed": (lambda: _good()[:-1], "arrays"),
    "more frames than listed": (lambda: [*_good(), b"\0" * 8], "arrays"),
    "an unknown array name": (_set_entry("directions", name="directionz"), "arrays"),
    "an array name that is a list": (_set_entry("directions", name=["directions"]), "arrays"),
    "an array name that is an object": (_set_entry("directions", name={"a": 1}), "arrays"),
    "a wrong dtype": (_set_entry("power_rgb", dtype="<i8"), "arrays"),
    "a map sent as float64": (_set_entry("env_radiance", dtype="<f8"), "arrays"),
    "a frame one byte short": (_truncated, "arrays"),
    "a shape of four axes": (_set_entry("sh9", shape=[9, 3, 1, 1]), "arrays"),
    "an environment mask of another size": (_mask_of_another_size, "arrays"),
    "powers of another count than the directions": (_powers_of_another_count, "arrays"),
    "solid angles of another count than the directions": (_solid_angles_of_another_count, "arrays"),
    "an environment that is not 2:1": (_environment_not_two_to_one, "arrays"),
    "SH9 of another shape": (_sh9_of_another_shape, "arrays"),
    "a NaN power": (_poke("power_rgb", (1, 2), np.nan), "values"),
    "an inf in the environment": (_poke("env_radiance", (3, 4, 1), np.inf), "values"),
    "an inf in a float16 environment": (_poke("env_radiance", (3, 4, 1), np.inf, _good), "values"),
    "a NaN in the specular map": (_poke("specular", (1, 1, 0), np.nan), "values"),
    "a negative power": (_poke("power_rgb", (0, 0), -1.0), "values"),
    "a negative ambient": (_poke("ambient_rgb", (1,), -0.5), "values"),
    "a zero direction": (_poke("directions", (2,), 0.0), "values"),
    "a header over MAX_HEADER_BYTES": (_over_the_header_limit, "header"),
    "a missing environment": (_without("env_radiance"), "arrays"),
    "a missing ambient": (_without("ambient_rgb"), "arrays"),
    "a missing mask": (_without("env_valid"), "arrays"),
    "an array listed twice": (_twice, "arrays"),
    "a confirm with frames": (lambda: [*encode_confirm(ORIGIN), b"\0" * 8], "arrays"),
    "a negative sequence": (_set(sequence=-1), "header"),
    "a sequence that is a bool": (_set(sequence=True), "header"),
    "a sequence that is text": (_set(sequence="4"), "header"),
    "a confirm with a negative sequence": (
        lambda: _with_header(encode_confirm(ORIGIN), _field(sequence=-1)),
        "header",
    ),
    "no session": (lambda: _with_header(_good(), lambda header: header.pop("session")), "header"),
    "a NaN capture time": (_set(captured=float("nan")), "header"),
    "a capture time too large for a float": (_set(captured=10**400), "header"),
    "an exposure too large for a float": (_set(exposures_s=[10**400]), "header"),
    "an integer longer than Python parses": (lambda: [b'{"n": ' + b"1" * 5000 + b"}"], "header"),
    "a scale of 0": (_set_entry("env_radiance", scale=0), "arrays"),
    "a NaN scale": (_set_entry("env_radiance", scale=float("nan")), "arrays"),
    "a negative scale": (_set_entry("env_radiance", scale=-2.0), "arrays"),
    "a scale too large for a float": (_set_entry("env_radiance", scale=10**400), "arrays"),
    "a specular map without its exponent": (_set(specular=None), "header"),
    "a specular exponent too large for a float": (
        _set(specular={"shininess": 10**400, "sequence": 1}),
        "header",
    ),
    "no material": (_set(material=[]), "header"),
    "another payload": (_set(payload="all"), "header"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_message_is_refused_with_its_reason(case):
    make, reason = MALFORMED[case]
    with pytest.raises(MessageError) as refused:
        decode(make())
    assert refused.value.reason == reason, str(refused.value)
    assert str(refused.value)


def test_a_message_over_the_size_allowed_is_refused_before_its_header_is_read():
    frames = _good()
    size = message_bytes(frames)
    assert isinstance(decode(frames, max_bytes=size), LightingMessage)
    with pytest.raises(MessageError, match=f"of {size} bytes, over the {size - 1} allowed") as refused:
        decode(frames, max_bytes=size - 1)
    assert refused.value.reason == "size"
    with pytest.raises(MessageError) as refused:
        decode([b"junk", b"\0" * 100], max_bytes=50)
    assert refused.value.reason == "size"


def test_a_message_of_more_lights_than_allowed_is_refused_by_its_shapes():
    """Eq. 4 costs pixels × lights: a peer may not send 10⁶ lights to set Site B's frame time."""
    count = MAX_LIGHTS + 1
    directions = np.tile([0.0, 1.0, 0.0], (count, 1))
    lights = LightSet(directions, np.ones((count, 3)), np.full(count, 1e-5))
    env = EnvironmentMap(np.ones((4, 8, 3), np.float32), np.ones((4, 8), bool), latlong_solid_angles(8, 4), 0)
    frames = encode_lighting(Lighting(None, env, lights), Origin("a", "s", 1, 0.0))
    with pytest.raises(MessageError, match=f"{count} lights") as refused:
        decode(frames)
    assert refused.value.reason == "arrays"
