"""``station replay`` on hostile fixtures (issue 16): it stays inside the fixture's folder, names
the manifest entry and never a fact about a file outside, checksums every file it uses
(``calib.json`` and the truth images included), refuses a manifest of the wrong types or of
impossible timestamps in one sentence, bounds a stream's length and paces with capped gaps,
and reads one bracket at a time."""

from __future__ import annotations

import json
import math
import shutil
import tracemalloc
from pathlib import Path

import pytest

from station.cli import main
from station.drivers import replay
from station.drivers.fixture_manifest import MANIFEST_BYTES_PER_BRACKET, MAX_BRACKETS
from tests.conftest import run_station
from tests.drivers.hostile_fixtures import FakeClock, edit_manifest, first_frame, listing, recorded, synthetic

FRAME = "camera0/000000_0.png"


def _replay(capsys, folder: Path, *options: str) -> tuple[int, str]:
    code = main(["replay", "--fixture", str(folder), *options])
    return code, capsys.readouterr().err


def _refusal(capsys, folder: Path, *options: str) -> str:
    """The one sentence ``station replay`` refuses ``folder`` with (exit code 2)."""
    code, err = _replay(capsys, folder, *options)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("station: error:"), err
    return lines[0]


def _repoint(fx: Path, name: str) -> None:
    """Make the first frame's record (and its files entry) name ``name`` instead."""

    def change(manifest: dict) -> None:
        manifest["files"][name] = manifest["files"].pop(FRAME)
        first_frame(manifest)["file"] = name

    edit_manifest(fx, change)


def _dotdot(fx: Path, outside: Path) -> str:
    shutil.copy(fx / FRAME, fx.parent / "x.png")  # the same bytes: only the place is wrong
    _repoint(fx, "../x.png")
    return "'../x.png'"


def _absolute(fx: Path, outside: Path) -> str:
    shutil.copy(fx / FRAME, outside / "x.png")
    _repoint(fx, str(outside / "x.png"))
    return repr(str(outside / "x.png"))


def _file_link(fx: Path, outside: Path) -> str:
    (fx / FRAME).rename(outside / "x.png")
    (fx / FRAME).symlink_to(outside / "x.png")
    return FRAME


def _folder_link(fx: Path, outside: Path) -> str:
    (fx / "camera0").rename(outside / "camera0")
    (fx / "camera0").symlink_to(outside / "camera0", target_is_directory=True)
    return FRAME


def _manifest_link(fx: Path, outside: Path) -> str:
    (fx / "manifest.json").rename(outside / "manifest.json")
    (fx / "manifest.json").symlink_to(outside / "manifest.json")
    return "manifest.json"


ESCAPES = {
    "dotdot": _dotdot,
    "absolute": _absolute,
    "file-symlink": _file_link,
    "folder-symlink": _folder_link,
    "manifest-symlink": _manifest_link,
}


@pytest.fixture
def fx(tmp_path: Path) -> Path:
    (tmp_path / "outside").mkdir()
    return recorded(tmp_path / "fx")


@pytest.mark.parametrize("escape", ESCAPES)
def test_a_manifest_path_that_leaves_the_fixture_is_refused_by_its_entry(fx, capsys, escape):
    entry = ESCAPES[escape](fx, fx.parent / "outside")
    message = _refusal(capsys, fx)
    assert entry in message and "inside" in message


@pytest.mark.parametrize("escape", ["dotdot", "manifest-symlink"])
def test_an_escape_is_one_sentence_through_the_command_line(fx, escape):
    ESCAPES[escape](fx, fx.parent / "outside")
    done = run_station(["replay", "--fixture", str(fx)])
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("station: error:")


@pytest.mark.parametrize("escape", ["dotdot", "absolute", "file-symlink"])
def test_a_refusal_tells_nothing_about_the_file_outside(fx, capsys, escape):
    """No size oracle: the secret's size (12345 bytes) never appears, whatever the entry says."""
    secret = fx.parent / "outside" / "secret"
    secret.write_bytes(b"s" * 12345)
    if escape == "file-symlink":
        (fx / FRAME).unlink()
        (fx / FRAME).symlink_to(secret)
    else:
        name = "../outside/secret" if escape == "dotdot" else str(secret)
        _repoint(fx, name)
        edit_manifest(fx, lambda m: m["files"][name].update(bytes=1))
    message = _refusal(capsys, fx)
    assert "12345" not in message


def test_calib_json_is_checksummed(fx, capsys):
    calib = fx / "calib.json"
    calib.write_text(calib.read_text().replace('"bit_depth": 10', '"bit_depth": 12'))
    assert "calib.json is corrupt" in _refusal(capsys, fx)


def test_a_symlinked_calib_json_is_refused(fx, capsys):
    (fx / "calib.json").rename(fx.parent / "outside" / "calib.json")
    (fx / "calib.json").symlink_to(fx.parent / "outside" / "calib.json")
    message = _refusal(capsys, fx)
    assert "calib.json" in message and "symbolic link" in message


def test_a_fixture_recorded_before_calib_json_was_checksummed_says_to_re_record(fx, capsys):
    edit_manifest(fx, lambda m: m["files"].pop("calib.json"))
    message = _refusal(capsys, fx)
    assert "calib.json" in message and "station record" in message


def test_the_truth_images_are_checked_too(fx, capsys):
    truth = fx / "truth" / "camera0_radiance.exr"
    data = bytearray(truth.read_bytes())
    data[-100] ^= 0xFF
    truth.write_bytes(bytes(data))
    assert "camera0_radiance.exr is corrupt" in _refusal(capsys, fx)


def _set(path: tuple, value: object):
    def change(manifest: dict) -> None:
        target = manifest
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return change


CAMERA = ("streams", "camera0")
SUBJECT = ("streams", "subject0")
FIRST = (*CAMERA, "brackets", 0, 0)


@pytest.mark.parametrize(
    "change, fragment",
    [
        (_set(("files", FRAME), 7), f"file entry '{FRAME}' needs a whole 'bytes'"),
        (_set(("files", FRAME, "sha256"), "beef"), "a hex 'sha256'"),
        (_set(("files",), [1]), "lacks its streams or files table"),
        (_set(("streams",), [["camera0", {}]]), "lacks its streams or files table"),
        (_set(CAMERA, 3), "unknown kind"),
        (_set((*CAMERA, "brackets", 0), {}), "non-empty list of frames"),
        (_set(FIRST, "frame"), "record 0 is not an object"),
        (_set((*CAMERA, "truth"), [1]), "'truth' that is not an object"),
        (_set((*CAMERA, "truth", "radiance"), "truth/elsewhere.exr"), "not in the manifest's files table"),
        (_set((*SUBJECT, "truth"), 5), "stream 'subject0' has a 'truth' that is not an object"),
        (_set((*SUBJECT, "truth"), {"radiance": "truth/elsewhere.exr"}), "not in the manifest's files table"),
        (_set((*CAMERA, "uri"), 5), "'uri' that is not text"),
        (_set((*SUBJECT, "intrinsics"), [1]), "intrinsics"),
        (_set((*FIRST, "file"), "camera0/unlisted.png"), "not in the manifest's files table"),
        (_set((*FIRST, "exposure_s"), "fast"), "'exposure_s'"),
        (_set((*FIRST, "exposure_s"), math.inf), "'exposure_s'"),
        (_set((*FIRST, "exposure_s"), 10**400), "'exposure_s'"),
        (_set((*FIRST, "exposure_s"), 0), "'exposure_s'"),
        (_set((*FIRST, "exposure_s"), 1e-300), "stream 'camera0': record 0 lacks a valid 'exposure_s'"),
        (_set((*FIRST, "exposure_s"), 1e5), "stream 'camera0': record 0 lacks a valid 'exposure_s'"),
        (_set((*FIRST, "gain"), -1.0), "'gain'"),
        (_set((*FIRST, "bit_depth"), 40), "'bit_depth'"),
        (_set((*FIRST, "sequence"), 1.5), "'sequence'"),
        (_set((*FIRST, "source_id"), None), "'source_id'"),
    ],
    ids=[
        "file-entry-int",
        "sha256-short",
        "files-list",
        "streams-list",
        "stream-int",
        "bracket-dict",
        "record-text",
        "truth-list",
        "truth-unlisted",
        "subject-truth-int",
        "subject-truth-unlisted",
        "uri-int",
        "intrinsics-list",
        "file-unlisted",
        "exposure-text",
        "exposure-inf",
        "exposure-10e400",
        "exposure-zero",
        "exposure-1e-300",
        "exposure-1e5",
        "gain-negative",
        "bit-depth-40",
        "sequence-fraction",
        "source-id-null",
    ],
)
def test_a_manifest_of_the_wrong_types_is_one_sentence(fx, capsys, change, fragment):
    edit_manifest(fx, change)
    assert fragment in _refusal(capsys, fx)


def _shift(path: tuple, make):
    def change(manifest: dict) -> None:
        records = manifest
        for key in path:
            records = records[key]
        first = records[0]["timestamp_s"] if "timestamp_s" in records[0] else records[0][0]["timestamp_s"]
        target = records[1] if "timestamp_s" in records[1] else records[1][0]
        target["timestamp_s"] = make(first)

    return change


@pytest.mark.parametrize(
    "change, fragment",
    [
        (_shift((*SUBJECT, "frames"), lambda t: math.inf), "record 1 lacks a valid 'timestamp_s'"),
        (_shift((*SUBJECT, "frames"), lambda t: math.nan), "record 1 lacks a valid 'timestamp_s'"),
        (_shift((*SUBJECT, "frames"), lambda t: -1.0), "record 1 lacks a valid 'timestamp_s'"),
        (_shift((*SUBJECT, "frames"), lambda t: t - 5), "frame 1 goes back in time"),
        (_shift((*CAMERA, "brackets"), lambda t: t - 5), "bracket 1 goes back in time"),
    ],
    ids=["inf", "nan", "negative", "frame-earlier", "bracket-earlier"],
)
@pytest.mark.parametrize("pace", [[], ["--pace"]], ids=["fast", "paced"])
def test_impossible_timestamps_are_refused(fx, capsys, change, fragment, pace):
    edit_manifest(fx, change)
    assert fragment in _refusal(capsys, fx, *pace)


@pytest.mark.parametrize("later", [lambda t: 1e12, lambda t: t + 1e6], ids=["at-1e12", "gap-1e6"])
def test_a_paced_replay_caps_each_gap_and_says_so(fx, capsys, monkeypatch, later):
    """A timestamp of 1e12 or a 1e6 s gap is played as MAX_GAP_S, never slept through."""
    edit_manifest(fx, _shift((*SUBJECT, "frames"), later))
    clock = FakeClock(monkeypatch)
    code, err = _replay(capsys, fx, "--pace")
    assert code == 0, err
    assert max(clock.slept) == pytest.approx(replay.MAX_GAP_S)
    assert "station: warning: replay:subject0 has a recorded gap" in err


def test_a_stream_over_the_bracket_limit_is_refused_before_any_image_is_read(tmp_path, capsys):
    fx = synthetic(tmp_path / "fx", MAX_BRACKETS + 1)
    (fx / "camera0" / "frame.png").unlink()  # a read would say it is missing
    message = _refusal(capsys, fx)
    assert f"lists {MAX_BRACKETS + 1} brackets, over the limit of {MAX_BRACKETS}" in message
    assert f"--max-brackets {MAX_BRACKETS + 1}" in message


def test_max_brackets_lowers_and_raises_the_limit(tmp_path, capsys):
    fx = synthetic(tmp_path / "fx", 11)
    assert "over the limit of 10" in _refusal(capsys, fx, "--max-brackets", "10")
    code, err = _replay(capsys, fx, "--max-brackets", "11")
    assert code == 0, err
    assert "is not at least 1" in _refusal(capsys, fx, "--max-brackets", "0")


def test_an_oversized_manifest_is_refused_from_its_size(fx, capsys):
    edit_manifest(fx, _set((*CAMERA, "uri"), "x" * MANIFEST_BYTES_PER_BRACKET))
    assert f"is over {MANIFEST_BYTES_PER_BRACKET} bytes" in _refusal(capsys, fx, "--max-brackets", "1")


def test_replay_holds_one_bracket_at_a_time(tmp_path, capsys):
    """100 brackets of 2 frames of 256×256×3: holding them would take 200 frames (39 MB)."""
    fx = synthetic(tmp_path / "fx", 100, exposures=2, size=256)
    frame_bytes = 256 * 256 * 3
    tracemalloc.start()
    try:
        code = main(["replay", "--fixture", str(fx)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 0
    assert "camera0: 100 brackets of 2 exposures" in capsys.readouterr().out
    assert peak < 20 * frame_bytes, f"peak {peak / 1e6:.1f} MB"


def test_a_checked_fixture_lists_its_calibration(fx, capsys):
    assert main(["replay", "--fixture", str(fx)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == "calib.json: 10-bit response, from ground truth of fake-mirrorball"
    manifest = json.loads((fx / "manifest.json").read_text())
    assert manifest["files"]["calib.json"] == listing(fx / "calib.json")
