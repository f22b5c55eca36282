"""One grammar for every command: inputs and outputs are named options, the old positional
spellings still work with a warning; --version, -v/-q, exit codes, defaults in --help,
``station config``, ball.json's format, and single commands' compute apart from start-up."""

import errno
import json
import logging
import tomllib
from pathlib import Path

import numpy as np
import pytest

import station.cli.devices
from station.cli import main
from station.core.imageio import write_image
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.loop.config import EXAMPLE, load_config, settings_from
from station.loop.settings import Settings
from station.probe.ballfit import FORMAT, VERSION
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT, run_station


@pytest.fixture(scope="module")
def probe(tmp_path_factory) -> dict[str, str]:
    """A small fake probe as an EXR and an 8-bit PNG, its calib.json, and a recorded fixture."""
    folder = tmp_path_factory.mktemp("probe")
    camera = FakeMirrorBallCamera(width=120, height=120, env_height=64, supersample=1)
    write_image(folder / "probe.exr", camera.truth.radiance)
    write_image(folder / "probe.png", (camera.grab().pixels >> 2).astype(np.uint8))
    camera.factory_calibration().save(folder / "calib.json")
    fixture = folder / "fixture"
    assert main(["record", "--source", SMALL_SUBJECT, "--frames", "1", "--out", str(fixture)]) == 0
    return {name: str(folder / name) for name in ("probe.exr", "probe.png", "calib.json", "fixture")} | {
        "dir": str(folder)
    }


OLD_SPELLINGS = {
    "merge": (
        lambda p: ["merge", "--calib", "linear", "--out", f"{p['dir']}/m.exr", SMALL_CAMERA],
        "--camera URI",
    ),
    "unwrap": (
        lambda p: ["unwrap", p["probe.exr"], "--calib", p["calib.json"], "--out", f"{p['dir']}/e.exr"],
        "--probe PROBE",
    ),
    "ball": (lambda p: ["ball", p["probe.png"]], "--image IMAGE"),
    "record": (
        lambda p: ["record", SMALL_SUBJECT, SMALL_SUBJECT, "--frames", "1", f"{p['dir']}/r", "--overwrite"],
        "--source SOURCE … --out DIR",
    ),
    "replay": (lambda p: ["replay", p["fixture"]], "--fixture DIR"),
}


@pytest.mark.parametrize("command", list(OLD_SPELLINGS))
def test_each_old_positional_spelling_still_works_and_warns(command, probe, capsys):
    argv, new = OLD_SPELLINGS[command]
    assert main(argv(probe)) == 0
    error = capsys.readouterr().err
    warnings = [line for line in error.splitlines() if "deprecated" in line]
    assert len(warnings) == 1 and warnings[0].startswith("station: warning: ") and new in warnings[0], error


@pytest.mark.parametrize(
    "argv, said",
    [
        ([SMALL_SUBJECT, "--frames", "1"], "station: error: station record needs --out DIR"),
        (
            ["--source", SMALL_SUBJECT, SMALL_SUBJECT, "--frames", "1", "--out", "{dir}/x"],
            "station: error: give station record --source once, not also as a positional",
        ),
        (
            ["--source", SMALL_SUBJECT, "--frames", "1", "{dir}/x"],
            "station: error: give station record --source once, not also as a positional",
        ),
    ],
)
def test_record_mixing_old_and_new_spellings_says_what_is_missing_or_doubled(
    argv, said, probe, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # where a source taken for the folder would be written
    assert main(["record", *(word.format(dir=probe["dir"]) for word in argv)]) == 2
    error = capsys.readouterr().err
    assert error == said + "\n", error  # one sentence, and no deprecation warning before it


@pytest.mark.parametrize("sources", [[SMALL_SUBJECT], [SMALL_CAMERA, SMALL_SUBJECT]])
def test_old_positional_sources_with_the_new_out_option_all_go_to_sources(sources, probe, capsys):
    out = f"{probe['dir']}/mixed{len(sources)}"
    assert main(["record", *sources, "--out", out, "--frames", "1"]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "deprecated" in line]
    assert len(warnings) == 1 and warnings[0].endswith("write --source SOURCE"), warnings
    assert main(["replay", "--fixture", out]) == 0
    replayed = capsys.readouterr().out
    assert "subject0: 1 subject frames" in replayed and ("camera0: 1 brackets" in replayed) == (
        len(sources) == 2
    )


def test_record_takes_its_sources_as_options_and_its_old_folder_after_the_options(probe, capsys):
    out = f"{probe['dir']}/both"
    argv = ["record", "--source", SMALL_CAMERA, "--source", SMALL_SUBJECT, "--frames", "1", "--out", out]
    assert main([*argv, "--exposures", "1/1000,1/60"]) == 0
    assert "deprecated" not in capsys.readouterr().err
    assert main(["replay", "--fixture", out]) == 0
    assert "camera0: 1 brackets" in capsys.readouterr().out


def test_ball_json_names_its_format_and_version(probe):
    out = Path(probe["dir"]) / "ball.json"
    assert main(["ball", "--image", probe["probe.png"], "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert (data["format"], data["version"]) == (FORMAT, VERSION) == ("station-ball", 1)
    assert data["pixel_convention"] == "opencv" and data["radius_px"] > 10


def test_version_and_the_top_level_help_state_the_grammar_and_exit_codes():
    done = run_station(["--version"])
    assert done.returncode == 0 and done.stdout.startswith("station 0.")
    text = " ".join(run_station(["--help"]).stdout.split())
    assert "every file or URI a command reads or writes is a named option" in text
    for code in ("0 done", "1 a runtime failure", "2 bad input", "130 interrupted"):
        assert code in text


@pytest.mark.parametrize(
    "argv, level",
    [
        (["devices"], logging.INFO),
        (["-q", "devices"], logging.WARNING),
        (["devices", "-q"], logging.WARNING),
        (["-q", "devices", "-q"], logging.ERROR),
        (["-v", "devices"], logging.DEBUG),
        (["devices", "-v"], logging.DEBUG),
    ],
)
def test_verbosity_goes_before_or_after_the_command(argv, level, capsys):
    assert main(argv) == 0
    assert logging.getLogger("station").level == level


@pytest.mark.parametrize(
    "failure, code, said",
    [
        (RuntimeError("the kernel fell over"), 1, "internal error: RuntimeError: the kernel fell over"),
        (KeyboardInterrupt(), 130, "interrupted"),
    ],
)
def test_a_runtime_failure_is_exit_1_and_ctrl_c_130(failure, code, said, monkeypatch, capsys):
    def broken(args):
        raise failure

    monkeypatch.setattr(station.cli.devices, "devices", broken)
    assert main(["devices"]) == code
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("station: ") and said in error
    assert "Traceback" not in error and ("rerun with -v" in error) == (code == 1)
    if code == 1:
        assert main(["devices", "-v"]) == 1
        error = capsys.readouterr().err
        assert "Traceback" in error and said in error.splitlines()[-1]


@pytest.mark.parametrize(
    "failure, code, said",
    [
        (OSError(errno.ENOSPC, "No space left on device", "out.exr"), 1, "No space left on device: out.exr"),
        (OSError(errno.EIO, "Input/output error"), 1, "Input/output error"),
        (
            FileNotFoundError(errno.ENOENT, "No such file or directory", "in.exr"),
            2,
            "No such file or directory: in.exr",
        ),
        (PermissionError(errno.EACCES, "Permission denied", "/root/x"), 2, "Permission denied: /root/x"),
        (IsADirectoryError(errno.EISDIR, "Is a directory", "d"), 2, "Is a directory: d"),
    ],
)
def test_a_file_the_input_names_wrongly_is_exit_2_and_a_failing_disk_exit_1(
    failure, code, said, monkeypatch, capsys
):
    def broken(args):
        raise failure

    monkeypatch.setattr(station.cli.devices, "devices", broken)
    assert main(["devices"]) == code
    assert capsys.readouterr().err == f"station: error: {said}\n"
    assert main(["devices", "-v"]) == code
    error = capsys.readouterr().err
    assert error.endswith(f"station: error: {said}\n") and ("Traceback" in error) == (code == 1)


@pytest.mark.parametrize(
    "command, defaults",
    [
        (["lights"], ["(default: median-cut)", "(default: 128)", "(default: 0.003)"]),
        (
            ["normals"],
            ["(default: smoothed)", "(default: 0.05)", "(default: opencl)", "an EXR is read as metres"],
        ),
        (["relight"], ["(default: smoothed)", "(default: prefiltered)", "(default: 0.3183,0.05,20)"]),
        (["unwrap"], ["(default: 360)"]),
        (["merge"], ["(default: auto)"]),
        (["calibrate"], ["(default: debevec)"]),
    ],
)
def test_every_default_shows_in_the_help(command, defaults, capsys):
    with pytest.raises(SystemExit):
        main([*command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert all(default in text for default in defaults), text
    assert "(default: None)" not in text and "(default: False)" not in text and "(default: none:" not in text


def test_config_defaults_is_the_shipped_example_and_reads_back_to_the_defaults(capsys):
    assert main(["config", "--defaults"]) == 0
    printed = capsys.readouterr().out
    assert printed == EXAMPLE.read_text(), "regenerate: station config --defaults > " + str(EXAMPLE)
    assert load_config(EXAMPLE) == Settings()
    sections = [line.split("]")[0] + "]" for line in printed.splitlines() if line.startswith("[")]
    assert sections == [f"[{name}]" for name in Settings.__dataclass_fields__]


def test_config_of_a_file_fills_in_every_key_and_reads_back_the_same(tmp_path, capsys):
    path = tmp_path / "station.toml"
    path.write_text('[run]\nwall = ["null:"]\nframes = 3\n[lights]\ncount = 64\n[material]\nks = 0\n')
    assert main(["config", "--config", str(path)]) == 0
    printed = capsys.readouterr().out
    assert settings_from(tomllib.loads(printed)) == load_config(path)
    assert "count = 64" in printed and 'method = "median-cut"' in printed
