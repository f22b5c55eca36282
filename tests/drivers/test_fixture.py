"""Fixtures: record → replay is lossless, and damage is reported by file name."""

import json
import time

import numpy as np
import pytest

from station.core.errors import EndOfStream, FixtureError, StationError
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.drivers.fixture import Fixture, FixtureWriter
from station.drivers.replay import ReplayCamera, ReplaySubject
from station.loop.recording import record, verify_fixture
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT


def _write_small_fixture(path):
    camera = FakeMirrorBallCamera(width=48, height=48, env_height=32, supersample=1, bits=12, latency=1)
    subject = FakeSubject(width=40, height=40, noise=True)
    brackets, frames = [], []
    with FixtureWriter(path) as writer:
        writer.add_stream("camera0", "camera", "fake://mirrorball")
        writer.add_stream("subject0", "subject", "fake://subject", intrinsics=subject.intrinsics.to_dict())
        for _ in range(2):
            brackets.append(camera.capture_bracket((1 / 8000, 1 / 500, 1 / 30)))
            writer.add_bracket("camera0", brackets[-1])
        for _ in range(3):
            frames.append(subject.read())
            writer.add_subject_frame("subject0", frames[-1], subject.truth.normals)
    return brackets, frames


def test_record_replay_round_trip_is_identical(tmp_path):
    brackets, frames = _write_small_fixture(tmp_path / "fx")
    camera = ReplayCamera(str(tmp_path / "fx"))
    for original in brackets:
        replayed = camera.capture_bracket()
        for a, b in zip(original.frames, replayed.frames, strict=True):
            np.testing.assert_array_equal(a.pixels, b.pixels)
            assert a.pixels.dtype == b.pixels.dtype
            for field in ("bit_depth", "exposure_s", "gain", "timestamp_s", "sequence", "source_id"):
                assert getattr(a, field) == getattr(b, field), field
    with pytest.raises(EndOfStream):
        camera.capture_bracket()
    subject = ReplaySubject(str(tmp_path / "fx"))
    for original in frames:
        replayed = subject.read()
        np.testing.assert_array_equal(original.depth_m, replayed.depth_m)
        np.testing.assert_array_equal(original.texture_rgb, replayed.texture_rgb)
        np.testing.assert_array_equal(original.mask, replayed.mask)
        assert original.intrinsics == replayed.intrinsics
        assert (original.timestamp_s, original.sequence) == (replayed.timestamp_s, replayed.sequence)
    with pytest.raises(EndOfStream):
        subject.read()


def test_replay_loops_and_checks_requested_exposures(tmp_path):
    brackets, _ = _write_small_fixture(tmp_path / "fx")
    camera = ReplayCamera(str(tmp_path / "fx"), loop=True)
    seen = [camera.capture_bracket().frames[0].sequence for _ in range(4)]
    assert seen == [brackets[0].frames[0].sequence, brackets[1].frames[0].sequence] * 2
    assert camera.default_exposures() == brackets[0].exposures_s
    with pytest.raises(StationError, match="recorded exposures"):
        camera.capture_bracket((1 / 10,))


def test_a_looping_camera_replay_decodes_each_bracket_once(tmp_path, monkeypatch):
    brackets, _ = _write_small_fixture(tmp_path / "fx")
    camera = ReplayCamera(str(tmp_path / "fx"), loop=True)
    reads = []
    original = Fixture.read
    monkeypatch.setattr(Fixture, "read", lambda self, *a, **k: reads.append(a) or original(self, *a, **k))
    first = [camera.capture_bracket() for _ in range(2)]
    again = [camera.capture_bracket() for _ in range(2)]
    assert len(reads) == sum(len(b.frames) for b in brackets)  # the second pass decodes nothing
    for a, b in zip(first, again, strict=True):
        assert a is b and not a.frames[0].pixels.flags.writeable
    once = ReplayCamera(str(tmp_path / "fx"))  # a single pass keeps nothing
    assert once.capture_bracket().frames[0].pixels.flags.writeable


def test_paced_replay_takes_the_recorded_time(tmp_path):
    _, frames = _write_small_fixture(tmp_path / "fx")
    span = frames[-1].timestamp_s - frames[0].timestamp_s
    subject = ReplaySubject(str(tmp_path / "fx"), pace=True)
    start = time.monotonic()
    for _ in frames:
        subject.read()
    assert time.monotonic() - start >= 0.9 * span


def test_record_command_stores_truth_and_calibration(tmp_path):
    out = record(
        [SMALL_CAMERA, SMALL_SUBJECT], 2, tmp_path / "fx", brackets=1, exposures_s=[1 / 1000, 1 / 60]
    )
    fixture = Fixture(out)
    assert fixture.stream_names("camera") == ["camera0"]
    assert fixture.count("camera0") == 1 and fixture.count("subject0") == 2
    truth = fixture.streams["camera0"]["truth"]
    radiance = fixture.read(truth["radiance"])
    assert radiance.shape == (96, 96, 3) and radiance.dtype == np.float32
    assert (out / "calib.json").is_file() and "calib.json" in fixture.files  # checksummed like the frames
    assert ReplayCamera(str(out)).factory_calibration().response.bit_depth == 10
    lines = verify_fixture(out)
    assert lines[0].startswith("camera0: 1 brackets of 2 exposures")
    assert lines[1].startswith("subject0: 2 subject frames, 96×96")


def test_a_failed_recording_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), FixtureWriter(tmp_path / "fx") as writer:
        writer.add_stream("camera0", "camera", "fake://mirrorball")
        raise RuntimeError("camera unplugged")
    assert list(tmp_path.iterdir()) == []


def test_existing_folder_is_not_overwritten_unless_asked(tmp_path):
    (tmp_path / "fx").mkdir()
    with pytest.raises(StationError, match="already exists"):
        FixtureWriter(tmp_path / "fx")


@pytest.mark.parametrize("damage", ["flip", "truncate", "delete"])
def test_damaged_frame_files_are_named(tmp_path, damage):
    _write_small_fixture(tmp_path / "fx")
    victim = tmp_path / "fx" / "camera0" / "000001_2.png"
    data = victim.read_bytes()
    if damage == "flip":
        victim.write_bytes(data[:100] + bytes([data[100] ^ 0xFF]) + data[101:])
    elif damage == "truncate":
        victim.write_bytes(data[: len(data) // 2])
    else:
        victim.unlink()
    camera = ReplayCamera(str(tmp_path / "fx"))
    camera.capture_bracket()  # the first bracket is intact
    with pytest.raises(FixtureError, match=r"000001_2\.png"):
        camera.capture_bracket()


def test_damaged_manifest_is_reported(tmp_path):
    _write_small_fixture(tmp_path / "fx")
    manifest = tmp_path / "fx" / "manifest.json"
    text = manifest.read_text()
    manifest.write_text(text[: len(text) // 2])
    with pytest.raises(FixtureError, match=r"manifest\.json is truncated"):
        Fixture(tmp_path / "fx")
    data = json.loads(text)
    data["version"] = 99
    manifest.write_text(json.dumps(data))
    with pytest.raises(FixtureError, match="version 99"):
        Fixture(tmp_path / "fx")
    data["version"] = 1
    del data["streams"]["camera0"]["brackets"][0][0]["exposure_s"]
    manifest.write_text(json.dumps(data))
    with pytest.raises(FixtureError, match="stream 'camera0': record 0 lacks a valid 'exposure_s'"):
        ReplayCamera(str(tmp_path / "fx"))


def test_bundled_demo_fixture_is_intact_and_small():
    from station.core.checkout import DEMO_FIXTURE

    lines = verify_fixture(DEMO_FIXTURE)
    assert any(line.startswith("camera0:") for line in lines)
    assert any(line.startswith("subject0:") for line in lines)
    size = sum(p.stat().st_size for p in DEMO_FIXTURE.rglob("*") if p.is_file())
    assert size < 5_000_000
