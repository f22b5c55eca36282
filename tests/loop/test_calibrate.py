"""station calibrate and station merge, end to end."""

import json
import logging

import numpy as np
import OpenImageIO as oiio
import pytest

from station.cli import main
from station.core import console
from station.core.calibration import Calibration
from station.core.console import configure
from station.core.imageio import read_image
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.loop.calibrate import calibrate, estimate_noise, measure_latency
from tests.conftest import run_station

FAKE = "fake://mirrorball?width=200&height=200&env_height=128&supersample=2&latency=2"


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_the_step_test_measures_the_true_latency(latency):
    camera = FakeMirrorBallCamera(width=64, height=64, env_height=32, supersample=1, latency=latency)
    camera.exposure_latency = 0  # what the driver believes must not matter
    assert measure_latency(camera, short_s=1 / 500, long_s=1 / 30) == latency


def test_photon_transfer_finds_the_full_well():
    camera = FakeMirrorBallCamera(width=200, height=200, env_height=128, supersample=1, bits=12)
    calibration = camera.factory_calibration()
    exposures = (1 / 256, 1 / 64, 1 / 16, 1 / 4)
    noise = estimate_noise(
        camera.capture_bracket(exposures), camera.capture_bracket(exposures), calibration.response
    )
    assert noise.full_well_e == pytest.approx(camera.truth.full_well, rel=0.1)


def test_calibrate_a_live_fake_writes_everything(tmp_path, capsys):
    out = tmp_path / "calib.json"
    code = main(
        [
            "calibrate",
            "--camera",
            FAKE,
            "--out",
            str(out),
            "--grey",
            "0,194,6,6",
            "--exposures",
            "1/64,1/16,1/4",
        ]
    )
    assert code == 0
    data = json.loads(out.read_text())
    assert data["format"] == "station-calibration" and data["version"] == 2
    assert (
        data["method"] == "debevec" and data["latency_frames"] == 2 and data["camera_id"] == "fake-mirrorball"
    )
    assert data["date"] and len(data["quality"]["residual_stops"]) == 3
    # The fake knows its lens, so the ball is located on the merged probe: d/R = 0.5 m / 0.05 m.
    assert data["quality"]["ball"]["how"] == "fitted" and data["quality"]["ball"][
        "d_over_r"
    ] == pytest.approx(10, rel=0.01)
    assert Calibration.load(out).ball is not None
    assert data["noise"]["full_well_e"] > 1000
    assert read_image(tmp_path / "calib.png").shape[2] == 3
    overlay = read_image(tmp_path / "calib_ball.png")  # the fitted outline, drawn for a person to check
    assert overlay.shape[:2] == (200, 200) and overlay.shape[2] == 3
    printed = capsys.readouterr().out
    assert "R: residual" in printed and "exposure latency: 2 frames" in printed
    assert "photon transfer" in printed and "calib_ball.png" in printed


def test_calibrate_and_merge_memorial(shared_data, tmp_path):
    calib = tmp_path / "calib.json"
    camera = f"files://{shared_data / 'memorial'}"
    assert main(["calibrate", "--camera", camera, "--out", str(calib), "--method", "mitsunaga"]) == 0
    assert Calibration.load(calib).latency_frames is None
    out = tmp_path / "radiance.exr"
    assert main(["merge", "--calib", str(calib), "--out", str(out), "--camera", camera]) == 0
    image = oiio.ImageInput.open(str(out))
    names = image.spec().channelnames
    pixels = image.read_image(oiio.FLOAT)
    image.close()
    assert set(names) == {
        "R",
        "G",
        "B",
        "variance.R",
        "variance.G",
        "variance.B",
        "flag.R",
        "flag.G",
        "flag.B",
    }
    assert np.all(np.isfinite(pixels))


def test_merge_linear_needs_no_calibration(tmp_path):
    out = tmp_path / "r.exr"
    assert main(["merge", "--calib", "linear", "--out", str(out), "--camera", FAKE]) == 0
    assert out.is_file()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["calibrate", "--camera", FAKE, "--out", "c.json", "--method", "guess"], "invalid choice: 'guess'"),
        (["calibrate", "--camera", FAKE, "--out", "c.json", "--grey", "1,2"], "is not x,y,w,h"),
        (
            ["calibrate", "--camera", FAKE, "--out", "c.json", "--exposures", "1/100"],
            "at least two exposures",
        ),
        (["calibrate", "--camera", FAKE, "--out", "c.json", "--exposures", "1/100,0"], "must be positive"),
        (["calibrate", "--camera", FAKE, "--out", "c.json", "--exposures", "1/100,1/100"], "twice"),
        (
            ["merge", "--calib", "none.json", "--out", "r.exr", "--camera", FAKE],
            "calibration file none.json does not exist",
        ),
        (
            ["merge", "--calib", "linear", "--out", "r.exr", "--camera", FAKE, "--weights", "flat"],
            "invalid choice: 'flat'",
        ),
        (["calibrate", "--camera", "files://nowhere", "--out", "c.json"], "does not exist"),
    ],
)
def test_calibrate_and_merge_refuse_bad_input_in_one_sentence(argv, message, tmp_path):
    done = run_station(argv, tmp_path)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.strip().splitlines() if line.startswith("station:")]
    assert len(lines) == 1 and message in lines[0], done.stderr
    assert "Traceback" not in done.stderr
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_calibrate_takes_the_ball_by_hand_with_a_given_lens(tmp_path):
    # The fake's lens: focal length for a 0.9-of-the-frame ball at d/R = 10, centred.
    focal = 0.45 * 200 / np.tan(np.arcsin(0.1))
    out = tmp_path / "calib.json"
    argv = ["calibrate", "--camera", FAKE, "--out", str(out), "--exposures", "1/64,1/16,1/4"]
    lens = ["--intrinsics", f"{focal},{focal},100,100", "--ball", "100,100,90"]
    assert main([*argv, *lens]) == 0
    ball = json.loads(out.read_text())["quality"]["ball"]
    assert ball["how"] == "given" and ball["d_over_r"] == pytest.approx(10, rel=1e-3)
    assert Calibration.load(out).intrinsics.fx == pytest.approx(focal)


def test_the_calibration_bar_names_each_step_and_ends_full(tmp_path, capsys, monkeypatch):
    """In a log each step is one line; the count never stands still across a named step, and
    the last line is the file written, at the bar's total."""
    root = logging.getLogger("station")
    monkeypatch.setattr(root, "handlers", root.handlers[:])
    monkeypatch.setattr(console, "_show_progress", False)
    configure(0)
    try:
        camera = FakeMirrorBallCamera(width=200, height=200, env_height=128, supersample=1, latency=1)
        calibrate(camera, tmp_path / "calib.json", exposures_s=(1 / 64, 1 / 16, 1 / 4))
    finally:
        monkeypatch.setattr(console, "_show_progress", False)
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("calibrate ")]
    counts = [tuple(map(int, line.split()[1].split("/"))) for line in lines]
    total = counts[0][1]
    assert [done for done, _ in counts] == list(range(total + 1))
    assert lines[0].endswith("step test: exposure latency") and lines[-1].endswith(
        f"wrote {tmp_path / 'calib.json'}"
    )
    assert any("fitting debevec" in line for line in lines) and any(
        "locating the ball" in line for line in lines
    )
