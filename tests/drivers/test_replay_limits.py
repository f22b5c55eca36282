"""The replay driver's bounds (issue 16): the bracket limit through a ``replay://`` URI, the
exposures per bracket, a paced replay's capped gaps, and the folder guard's refusals."""

from __future__ import annotations

import os

import pytest

from station.core.errors import FixtureError, StationError
from station.core.frames import EXPOSURE_RANGE_S
from station.drivers.confined import Refused, digest_inside, name_problem
from station.drivers.fixture import Fixture
from station.drivers.fixture_manifest import MANIFEST_BYTES_PER_BRACKET, MAX_EXPOSURES
from station.drivers.replay import MAX_GAP_S, ReplayCamera, ReplaySubject
from station.drivers.sources import open_camera, open_source
from tests.drivers.hostile_fixtures import FakeClock, edit_manifest, recorded, synthetic


@pytest.mark.parametrize("opener", [open_camera, open_source], ids=["open_camera", "open_source"])
def test_a_replay_uri_sets_the_bracket_limit(tmp_path, opener):
    fx = synthetic(tmp_path / "fx", 5)
    with pytest.raises(FixtureError, match="lists 5 brackets, over the limit of 4"):
        opener(f"replay://{fx}?max_brackets=4")
    camera = opener(f"replay://{fx}?max_brackets=5")
    assert isinstance(camera, ReplayCamera) and camera.fixture.count("camera0") == 5
    with pytest.raises(StationError, match="max_brackets='many' is not a whole number"):
        opener(f"replay://{fx}?max_brackets=many")


def test_a_bracket_of_too_many_exposures_is_refused(tmp_path):
    fx = synthetic(tmp_path / "fx", 1, exposures=MAX_EXPOSURES + 1)
    with pytest.raises(FixtureError, match=f"bracket 0 holds {MAX_EXPOSURES + 1} frames, over the limit"):
        Fixture(fx)
    assert Fixture(synthetic(tmp_path / "ok", 1, exposures=MAX_EXPOSURES)).count("camera0") == 1


def _as_recorded(manifest: dict) -> None:
    """Give each frame of the first bracket its own file entry and a recorder's long values,
    as ``station record`` writes them."""
    files = manifest["files"]
    shared = files.pop("camera0/frame.png")
    for k, frame in enumerate(manifest["streams"]["camera0"]["brackets"][0]):
        frame.update(
            file=f"camera0/000000_{k}.png",
            source_id="fake-mirrorball",
            timestamp_s=20000.624406878 + k * 0.040123456,
            exposure_s=0.0020829999999999998,
        )
        files[frame["file"]] = shared


def test_a_recorded_bracket_at_the_exposure_limit_is_not_refused_by_its_size(tmp_path):
    """64 frames as the recorder lays them out take about 23 kB: within the limit of one bracket."""
    fx = synthetic(tmp_path / "fx", 1, exposures=MAX_EXPOSURES)
    edit_manifest(fx, _as_recorded, indent=1)
    size = (fx / "manifest.json").stat().st_size
    assert 16_000 < size < MANIFEST_BYTES_PER_BRACKET
    assert Fixture(fx, max_brackets=1).count("camera0") == 1


@pytest.mark.parametrize("end", [0, 1], ids=["shortest", "longest"])
def test_an_exposure_is_checked_against_the_range_when_the_fixture_opens(tmp_path, end):
    """Each end of EXPOSURE_RANGE_S opens; a tenth or ten times beyond it is refused, naming
    the manifest, the stream, the record and the range."""
    fx = synthetic(tmp_path / "fx", 1, exposures=2)
    limit = EXPOSURE_RANGE_S[end]
    edit_manifest(fx, lambda m: m["streams"]["camera0"]["brackets"][0][1].update(exposure_s=limit))
    assert Fixture(fx).count("camera0") == 1
    beyond = limit / 10 if end == 0 else limit * 10
    edit_manifest(fx, lambda m: m["streams"]["camera0"]["brackets"][0][1].update(exposure_s=beyond))
    with pytest.raises(FixtureError) as refused:
        Fixture(fx)
    assert str(refused.value) == (
        f"{fx / 'manifest.json'}: stream 'camera0': record 1 lacks a valid 'exposure_s' "
        "(a number of seconds from 1e-07 to 10000)"
    )


def test_a_paced_camera_replay_never_waits_longer_than_the_cap(tmp_path, monkeypatch, caplog):
    fx = synthetic(tmp_path / "fx", 3)

    def stall(manifest: dict) -> None:
        brackets = manifest["streams"]["camera0"]["brackets"]
        brackets[1][0]["timestamp_s"] = 1e6
        brackets[2][0]["timestamp_s"] = 1e12

    edit_manifest(fx, stall)
    clock = FakeClock(monkeypatch)
    camera = ReplayCamera(str(fx), pace=True)
    assert [camera.capture_bracket().frames[0].timestamp_s for _ in range(3)] == [1.0, 1e6, 1e12]
    assert clock.slept == pytest.approx([MAX_GAP_S, MAX_GAP_S])
    assert "a paced replay waits at most" in caplog.text


def test_a_short_gap_is_kept_and_no_warning_given(tmp_path, monkeypatch, caplog):
    fx = recorded(tmp_path / "fx")
    recorded_gap = ReplaySubject(str(fx)).fixture.timestamps("subject0")
    clock = FakeClock(monkeypatch)
    subject = ReplaySubject(str(fx), pace=True)
    subject.read(), subject.read()
    assert sum(clock.slept) == pytest.approx(recorded_gap[1] - recorded_gap[0])
    assert "waits at most" not in caplog.text


@pytest.mark.parametrize(
    "name, problem",
    [
        ("../x.png", "leaves the fixture folder"),
        ("camera0/../../x.png", "leaves the fixture folder"),
        ("/etc/passwd", "is an absolute path"),
        ("camera0//x.png", "not a plain relative path"),
        ("./x.png", "not a plain relative path"),
        ("camera0\\..\\x.png", "backslash"),
        ("x\0.png", "NUL"),
        ("", "is not a file name"),
        (7, "is not a file name"),
    ],
)
def test_names_that_could_leave_the_folder_are_refused_from_their_text(name, problem):
    assert problem in name_problem(name)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "pipe.png")
    with pytest.raises(Refused, match="is not a regular file"):
        digest_inside(tmp_path, "pipe.png", 100)


def test_a_file_longer_than_listed_is_read_only_to_the_listed_size(tmp_path):
    (tmp_path / "long.png").write_bytes(b"x" * 5000)
    size, _ = digest_inside(tmp_path, "long.png", 11)
    assert size == 11
