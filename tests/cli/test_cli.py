"""The station command end to end: help, the loop on fakes, the demo, and one-sentence errors."""

import json
import os

import numpy as np
import pytest

import station.kernels.runtime
from station.cli import main
from station.core.checkout import DEMO_FIXTURE
from station.core.imageio import read_image
from tests.conftest import ROOT, SMALL_CAMERA, SMALL_SUBJECT, run_on_fakes, run_station

NULL_WALL = ["--wall", "null:"]


def test_help_works_as_a_module_and_a_script():
    for argv in (["--help"], ["run", "-h"]):
        done = run_station(argv)
        assert done.returncode == 0
        assert "station" in done.stdout


def test_run_on_fakes_writes_frames_and_a_summary(tmp_path):
    code = main(
        [
            *run_on_fakes(f"files:{tmp_path / 'wall'}", "null:"),
            "--frames",
            "3",
            "--summary",
            str(tmp_path / "summary.json"),
        ]
    )
    assert code == 0
    pngs = sorted((tmp_path / "wall").glob("frame_*.png"))
    exrs = sorted((tmp_path / "wall").glob("frame_*.exr"))
    assert len(pngs) == 3 and len(exrs) == 3
    assert not list((tmp_path / "wall").glob(".*"))  # no temporary leftovers
    linear = read_image(exrs[0])
    assert np.all(np.isfinite(linear)) and linear.max() > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["frames"] == 3 and summary["lighting_updates"] >= 1
    assert summary["shown"] == {f"files:{tmp_path / 'wall'}": 3, "null:": 3}
    stages = {
        "capture",
        "merge",
        "unwrap",
        "lights",
        "subject",
        "normals",
        "relight",
        "tonemap",
        "show files",
    }
    assert stages <= set(summary["stage_ms"]) | set(summary.get("first_ms", {}))


def test_run_reads_options_from_a_config_file(tmp_path, monkeypatch):
    monkeypatch.delenv("STATION_CL_DEVICE", raising=False)  # restored after the test
    asked = []
    choose = station.kernels.runtime.select_device
    monkeypatch.setattr(
        station.kernels.runtime, "select_device", lambda wanted: asked.append(wanted) or choose(wanted)
    )
    config = tmp_path / "station.toml"
    config.write_text(
        f'[run]\ncamera = "{SMALL_CAMERA}"\nsubject = "{SMALL_SUBJECT}"\nwall = ["null:"]\nframes = 2\n'
        'lighting_interval_s = 0.2\n[lights]\nmethod = "latlong"\ncount = 32\ncull_threshold = 0.2\n'
        '[kernels]\ndevice = "PoCL"\n'
    )
    assert main(["run", "--config", str(config), "--summary", str(tmp_path / "s.json")]) == 0
    assert set(asked) == {"PoCL"}  # the config's device reaches the kernels as an argument
    assert "STATION_CL_DEVICE" not in os.environ  # ... not through the environment
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["frames"] == 2 and summary["lighting_updates"] >= 1
    # 32 sampled; a fifth of the mean total is a high bar, so the dim ones fold into ambient.
    assert summary["lights_sampled"] == 32 and 0 < summary["lights"] < 32


def test_demo_writes_frames_summary_and_contact_sheet(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--seconds", "0.5"]) == 0
    assert len(list((tmp_path / "frames").glob("*.png"))) >= 2
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["frames"] >= 2 and summary["fps"] > 0
    sheet = read_image(tmp_path / "contact_sheet.png")
    assert sheet.shape[0] == 280 and sheet.shape[1] > 4 * 200 and sheet.dtype == np.uint8


def test_record_then_replay_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "fx"
    assert (
        main(
            [
                *("record", "--source", SMALL_CAMERA, "--source", SMALL_SUBJECT, "--frames", "2"),
                *("--exposures", "1/1000,1/60", "--out", str(out)),
            ]
        )
        == 0
    )
    assert main(["replay", "--fixture", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "camera0: 2 brackets of 2 exposures" in printed and "subject0: 2 subject frames" in printed
    wall = tmp_path / "wall"
    assert (
        main(
            ["run", "--camera", f"replay://{out}", "--subject", f"replay://{out}", "--wall", f"files:{wall}"]
        )
        == 0
    )
    assert len(list(wall.glob("*.png"))) == 2


def test_devices_lists_what_there_is(capsys):
    assert main(["devices"]) == 0
    printed = capsys.readouterr().out
    assert "OpenCL devices:" in printed and "fake://mirrorball" in printed and "V4L2 cameras:" in printed
    assert "USB cameras (UVC and PTP, through pyusb):" in printed


def test_devices_lists_usb_cameras_through_pyusb(capsys, monkeypatch):
    from station.drivers import usb_devices
    from tests.drivers.fake_usb import FakeBackend, FakePtpCamera

    monkeypatch.setattr(usb_devices, "default_backend", FakeBackend(FakePtpCamera()))
    assert main(["devices"]) == 0
    assert "usb://04a9:3294" in capsys.readouterr().out


def _corrupt_copy(tmp_path):
    import shutil

    copy = tmp_path / "demo"
    shutil.copytree(DEMO_FIXTURE, copy)
    victim = copy / "subject0" / "000001_depth.exr"
    victim.write_bytes(victim.read_bytes()[:1000])
    return copy


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "--camera", "fake://ball", "--subject", SMALL_SUBJECT, *NULL_WALL], "not fake://ball"),
        (["run", "--camera", SMALL_CAMERA, "--subject", SMALL_SUBJECT], "needs at least one --wall"),
        (["run", "--camera", SMALL_CAMERA], "and --subject URI"),
        (["run", "--camera", SMALL_CAMERA, "--lighting", "tcp://127.0.0.1:5556"], "exclude each other"),
        (
            ["run", "--lighting", "tcp://10.1.2.3:5556", "--subject", SMALL_SUBJECT, *NULL_WALL],
            "station keys",
        ),
        (["publish", "--camera", SMALL_CAMERA, "--bind", "tcp://*:5556"], "station keys"),
        (["run", "--camera", SMALL_CAMERA, "--subject", SMALL_SUBJECT, "--wall", "screen:"], "is not one of"),
        (
            ["run", "--camera", SMALL_CAMERA, "--subject", SMALL_SUBJECT, *NULL_WALL, "--frames", "0"],
            "--frames 0",
        ),
        (
            ["run", "--camera", SMALL_CAMERA, "--subject", SMALL_SUBJECT, *NULL_WALL, "--calib", "no.json"],
            "calibration file no.json does not exist",
        ),
        (
            ["run", "--camera", SMALL_CAMERA, "--subject", SMALL_SUBJECT, "--exposures", "1/0"],
            "not an exposure",
        ),
        (["run", "--config", "none.toml"], "config file none.toml does not exist"),
        (["run", "--frames", "many"], "invalid int value"),
        (["record", "--source", SMALL_CAMERA, "--frames", "1"], "station record needs --out DIR"),
        (["record", "--out", "fx", "--frames", "1"], "station record needs --source SOURCE"),
        (["replay", "--fixture", "no/such/fixture"], "fixture folder no/such/fixture does not exist"),
        (["replay"], "station replay needs --fixture DIR"),
        (["replay", "--fixture", "a", "b"], "give station replay --fixture once"),
        (["merge", "--calib", "linear", "--out", "r.exr"], "station merge needs --camera URI"),
        (["lights", "--env", "e.exr", "--out", "l.json", "stray"], "unrecognized arguments: stray"),
        (["demo", "--fixture", "no/such/fixture"], "demo fixture no/such/fixture is missing"),
        (["fly"], "invalid choice"),
    ],
)
def test_bad_input_is_one_sentence_and_exit_code_2(argv, message, tmp_path):
    done = run_station(argv, tmp_path)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.strip().splitlines() if "OpenCL:" not in line]
    assert len(lines) == 1 and lines[0].startswith("station: error:"), done.stderr
    assert message in lines[0]


def test_a_corrupt_fixture_is_named_and_nothing_half_written(tmp_path):
    fixture = _corrupt_copy(tmp_path)
    out = tmp_path / "out"
    done = run_station(["demo", "--fixture", str(fixture), "--out", str(out)])
    assert done.returncode == 2
    assert "000001_depth.exr" in done.stderr and "Traceback" not in done.stderr
    assert not (out / "summary.json").exists() and not (out / "contact_sheet.png").exists()


def test_lights_command_writes_a_light_set(tmp_path, capsys):
    from station.core.imageio import write_image
    from station.core.lightset import LightSet
    from station.drivers.environments import load_environment

    write_image(tmp_path / "env.exr", load_environment("sky", 64))
    out = tmp_path / "lights.json"
    assert (
        main(
            [
                "lights",
                "--env",
                str(tmp_path / "env.exr"),
                "--method",
                "median-cut",
                "--count",
                "32",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert LightSet.load(out).count == 32
    printed = capsys.readouterr().out
    assert "32 lights by median-cut" in printed and "lights: " in printed and " compute (start-up " in printed


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--method", "guess"], "invalid choice: 'guess'"),
        (["--count", "0"], "light count 0"),
        ([], "does not exist"),
    ],
)
def test_lights_command_refuses_bad_input(tmp_path, extra, message):
    env = tmp_path / "env.exr" if extra else tmp_path / "missing.exr"
    if extra:
        from station.core.imageio import write_image
        from station.drivers.environments import load_environment

        write_image(env, load_environment("panels", 16))
    done = run_station(["lights", "--env", str(env), "--out", str(tmp_path / "l.json"), *extra])
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "l.json").exists()


def test_unwrap_command_from_calib_or_from_the_outline(tmp_path):
    import numpy as np

    from station.core.imageio import write_image
    from station.drivers.fake_camera import FakeMirrorBallCamera

    camera = FakeMirrorBallCamera(width=120, height=120, env_height=64, supersample=1)
    t = camera.truth
    write_image(tmp_path / "probe.exr", t.radiance)
    camera.factory_calibration().save(tmp_path / "calib.json")
    assert (
        main(
            [
                "unwrap",
                "--probe",
                str(tmp_path / "probe.exr"),
                "--out",
                str(tmp_path / "a.exr"),
                "--calib",
                str(tmp_path / "calib.json"),
                "--width",
                "72",
            ]
        )
        == 0
    )
    ys, xs = np.nonzero(t.ball_mask)
    outline = f"{xs.mean() + 0.5},{ys.mean() + 0.5},{np.sqrt(t.ball_mask.sum() / np.pi)}"
    k = t.intrinsics
    assert (
        main(
            [
                "unwrap",
                "--probe",
                str(tmp_path / "probe.exr"),
                "--out",
                str(tmp_path / "b.exr"),
                "--ball",
                outline,
                "--intrinsics",
                f"{k.fx},{k.fy},{k.cx},{k.cy}",
                "--width",
                "72",
            ]
        )
        == 0
    )
    a, b = read_image(tmp_path / "a.exr"), read_image(tmp_path / "b.exr")
    assert a.shape == (36, 72, 3) and np.median(np.abs(a - b) / np.maximum(a, 1e-6)) < 0.02


def test_from_image_circle_recovers_d_over_r():
    import numpy as np

    from station.core.mirrorball import BallGeometry
    from station.drivers.fake_camera import FakeMirrorBallCamera

    for d_over_r in (3, 8, 100):
        t = FakeMirrorBallCamera(
            width=400, height=400, distance_m=0.05 * d_over_r, env_height=32, supersample=1
        ).truth
        ys, xs = np.nonzero(t.ball_mask)
        ball = BallGeometry.from_image_circle(
            xs.mean() + 0.5, ys.mean() + 0.5, np.sqrt(t.ball_mask.sum() / np.pi), t.intrinsics, radius_m=0.05
        )
        assert ball.distance_m / ball.radius_m == pytest.approx(d_over_r, rel=0.01)


@pytest.mark.parametrize(
    "extra, message",
    [
        ([], "needs --calib"),
        (["--ball", "1,2"], "is not cx,cy,r"),
        (["--ball", "5,5,0", "--intrinsics", "9,9,5,5"], "must be positive"),
    ],
)
def test_unwrap_refuses_missing_or_bad_geometry(tmp_path, extra, message):
    import numpy as np

    from station.core.imageio import write_image

    write_image(tmp_path / "p.exr", np.ones((10, 10, 3), np.float32))
    done = run_station(
        ["unwrap", "--probe", str(tmp_path / "p.exr"), "--out", str(tmp_path / "e.exr"), *extra]
    )
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "e.exr").exists()


def test_station_bench_names_every_benchmark_file_and_refuses_others():
    from station.cli.tools import BENCHMARKS

    bench = ROOT / "station" / "bench"
    for name, script in BENCHMARKS.items():  # a module, or a package run by its __main__
        assert (bench / f"{script}.py").is_file() or (bench / script / "__main__.py").is_file(), name
    result = run_station(["bench", "nonsense"])
    assert result.returncode == 2 and "invalid choice: 'nonsense'" in result.stderr
