"""A recorded lighting stream (issue 17): stored byte for byte, replayed at the recorded pace,
each loop pass a new Site A session, and a damaged or oversized message refused by name."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import EndOfStream, FixtureError, StationError
from station.core.lighting_decode import decode
from station.core.lighting_message import (
    MAX_MESSAGE_BYTES,
    Confirm,
    LightingMessage,
    Origin,
    encode_confirm,
    encode_lighting,
)
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import EnvironmentMap, Lighting, SpecularMap
from station.drivers.fixture import Fixture, FixtureWriter
from station.drivers.replay import MAX_GAP_S, ReplayLighting
from tests.drivers.hostile_fixtures import FakeClock, edit_manifest

STREAM = "lighting0"


def small_lighting(brightness: float = 1.0) -> Lighting:
    """A 16×32 environment with one light and the maps Site B shades with (so it needs no completion)."""
    radiance = np.full((16, 32, 3), 0.25 * brightness, np.float32)
    radiance[3, 7] = 500.0 * brightness
    env = EnvironmentMap(radiance, np.ones((16, 32), bool), latlong_solid_angles(32, 16), sequence=0)
    maps = np.full((8, 16, 3), 0.5 * brightness, np.float32)
    lights = LightSet(
        np.array([[0.0, 1.0, 0.0]]), np.array([[brightness] * 3]), np.array([0.01]), irradiance=maps
    )
    return Lighting(hdr=None, env=env, lights=lights, specular=SpecularMap(maps, Material().shininess))


def as_bytes(frames: list) -> list[bytes]:
    return [bytes(memoryview(frame)) for frame in frames]


def site_a_message(k: int, session: str = "s1") -> list[bytes]:
    """Site A's ``k``-th message: a lighting when ``k`` is even, else a confirm of the one before."""
    origin = Origin("site-a", session, k - k % 2, 1000.0 + k)
    if k % 2:
        return encode_confirm(origin)
    return as_bytes(encode_lighting(small_lighting(1.0 + k), origin, material=asdict(Material())))


def site_a_messages(count: int) -> list[list[bytes]]:
    return [site_a_message(k) for k in range(count)]


def write_lighting(
    folder: Path, messages: list[list[bytes]], times_s: list[float], streams: tuple[str, ...] = (STREAM,)
) -> Path:
    """A fixture whose lighting ``streams`` each hold ``messages``, received at ``times_s``."""
    with FixtureWriter(folder) as writer:
        for stream in streams:
            writer.add_stream(stream, "lighting", "tcp://127.0.0.1:5556", source_id="tcp://127.0.0.1:5556")
            for frames, time_s in zip(messages, times_s, strict=True):
                writer.add_lighting_message(stream, frames, time_s)
    return folder


def read_all(replay: ReplayLighting) -> list[list[bytes]]:
    messages = []
    while True:
        try:
            messages.extend(replay.receive(MAX_GAP_S))
        except EndOfStream:
            return messages


def test_a_recorded_stream_replays_byte_for_byte_and_ends(tmp_path):
    messages = site_a_messages(3)
    fx = write_lighting(tmp_path / "fx", messages, [10.0, 10.1, 10.2])
    with ReplayLighting(str(fx), pace=False) as replay:
        assert replay.source_id == f"replay://{fx}?stream={STREAM}"
        assert replay.connected
        assert [replay.receive(0.1) for _ in messages] == [[m] for m in messages]
        with pytest.raises(EndOfStream):
            replay.receive(0.1)
        assert not replay.connected
        assert replay.report() == {"recorded": 3, "pass": 0}
    kinds = [type(decode(m)) for m in messages]
    assert kinds == [LightingMessage, Confirm, LightingMessage]


def test_a_lighting_replay_is_paced_by_default_and_gives_what_is_due(tmp_path, monkeypatch):
    """Two messages received together come in one receive; a receive waits at most its timeout."""
    messages = site_a_messages(4)
    fx = write_lighting(tmp_path / "fx", messages, [10.0, 10.5, 10.5, 11.0])
    clock = FakeClock(monkeypatch)
    replay = ReplayLighting(str(fx))
    assert replay.receive(0.1) == [messages[0]]
    assert replay.receive(0.1) == []
    assert replay.receive(1.0) == messages[1:3]
    assert replay.receive(1.0) == [messages[3]]
    with pytest.raises(EndOfStream):
        replay.receive(1.0)
    assert clock.slept == pytest.approx([0.1, 0.4, 0.5])


def test_each_loop_pass_is_a_new_session_and_keeps_the_cadence(tmp_path, monkeypatch):
    messages = site_a_messages(3)
    fx = write_lighting(tmp_path / "fx", messages, [10.0, 11.0, 12.0])
    clock = FakeClock(monkeypatch)
    replay = ReplayLighting(str(fx), loop=True)
    played = [frames for _ in range(7) for frames in replay.receive(MAX_GAP_S)]
    assert played[:3] == messages
    assert clock.slept == pytest.approx([1.0] * 6)  # the mean gap between passes too
    assert replay.report() == {"recorded": 3, "pass": 2}
    sessions = [decode(frames).origin.session for frames in played]
    assert sessions == ["s1"] * 3 + ["s1-pass1"] * 3 + ["s1-pass2"]
    for original, again in zip(messages, played[3:6], strict=True):
        assert again[1:] == original[1:]  # only the header changes
        header, before = json.loads(again[0]), json.loads(original[0])
        assert header == {**before, "session": "s1-pass1"}


def test_a_frame_that_is_no_header_is_replayed_as_it_was(tmp_path):
    """A recorded message Site B refuses is refused again on every pass, never repaired."""
    messages = [[b"not a header", b"\x00\x01"], *site_a_messages(1)]
    fx = write_lighting(tmp_path / "fx", messages, [1.0, 1.0])
    replay = ReplayLighting(str(fx), loop=True, pace=False)
    assert [replay.receive(0.1)[0] for _ in range(4)][2] == messages[0]


def test_the_stream_is_picked_by_name(tmp_path):
    fx = write_lighting(tmp_path / "fx", site_a_messages(1), [1.0], streams=("lighting0", "lighting1"))
    assert ReplayLighting(str(fx), stream="lighting1").source_id.endswith("?stream=lighting1")
    with pytest.raises(StationError, match=r"has lighting streams \['lighting0', 'lighting1'\]; pick one"):
        ReplayLighting(str(fx))
    with pytest.raises(StationError, match="has no lighting stream 'camera0'"):
        ReplayLighting(str(fx), stream="camera0")


def test_a_corrupted_message_file_is_refused_by_its_checksum(tmp_path):
    fx = write_lighting(tmp_path / "fx", site_a_messages(2), [1.0, 2.0])
    path = fx / STREAM / "000001.msg"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    replay = ReplayLighting(str(fx), pace=False)
    replay.receive(0.1)
    with pytest.raises(FixtureError, match=f"{path} is corrupt"):
        replay.receive(0.1)


def test_a_file_longer_than_listed_is_refused(tmp_path):
    fx = write_lighting(tmp_path / "fx", site_a_messages(1), [1.0])
    with open(fx / STREAM / "000000.msg", "ab") as file:
        file.write(b"\0" * 4096)
    with pytest.raises(FixtureError, match="is truncated or altered"):
        Fixture(fx).lighting_message(STREAM, 0)


def test_an_oversized_message_is_refused_before_it_is_read(tmp_path):
    """The manifest's listed size is checked when the fixture opens (the file is never that big)."""
    fx = write_lighting(tmp_path / "fx", site_a_messages(1), [1.0])

    def oversize(manifest: dict) -> None:
        manifest["files"][f"{STREAM}/000000.msg"]["bytes"] = MAX_MESSAGE_BYTES + 1
        manifest["streams"][STREAM]["messages"][0]["frame_bytes"] = [MAX_MESSAGE_BYTES + 1]

    edit_manifest(fx, oversize)
    with pytest.raises(FixtureError, match=f"message 0 is {MAX_MESSAGE_BYTES + 1} bytes, over the"):
        Fixture(fx)


def test_frame_sizes_that_do_not_fill_the_file_are_refused(tmp_path):
    fx = write_lighting(tmp_path / "fx", site_a_messages(1), [1.0])
    edit_manifest(fx, lambda m: m["streams"][STREAM]["messages"][0]["frame_bytes"].append(1))
    with pytest.raises(FixtureError, match="message 0's frame_bytes add up to"):
        Fixture(fx)
    edit_manifest(fx, lambda m: m["streams"][STREAM]["messages"][0].update(frame_bytes=[-1]))
    with pytest.raises(FixtureError, match="record 0 lacks a valid 'frame_bytes'"):
        Fixture(fx)


def test_the_writer_refuses_a_message_a_fixture_could_not_hold(tmp_path):
    with FixtureWriter(tmp_path / "fx") as writer:
        writer.add_stream(STREAM, "lighting", "tcp://127.0.0.1:5556")
        with pytest.raises(StationError, match="cannot be recorded"):
            writer.add_lighting_message(STREAM, [np.zeros(MAX_MESSAGE_BYTES + 1, np.uint8)], 1.0)
        with pytest.raises(StationError, match="cannot be recorded"):
            writer.add_lighting_message(STREAM, [], 1.0)


def test_camera_and_subject_fixtures_still_open():
    demo = Fixture(Path(__file__).parents[2] / "fixtures" / "demo")
    assert demo.stream_names("camera") == ["camera0"] and demo.stream_names("subject") == ["subject0"]
    assert demo.count("camera0") == len(demo.timestamps("camera0")) > 0
    assert demo.stream_names("lighting") == []


def test_stream_lighting_names_a_fixture_s_one_lighting_stream(tmp_path):
    """The issue's spelling, replay://DIR?stream=lighting, picks the only lighting stream."""
    fx = write_lighting(tmp_path / "fx", site_a_messages(1), [1.0])
    assert ReplayLighting(str(fx), stream="lighting").stream == STREAM
    two = write_lighting(tmp_path / "two", site_a_messages(1), [1.0], streams=("lighting0", "lighting1"))
    with pytest.raises(StationError, match="pick one"):
        ReplayLighting(str(two), stream="lighting")
