"""Geometry, radiance, times and light sets that cannot be, met where a user meets them: each is
refused by the command in one sentence with exit code 2, before any work and before any file is
written (issue 16, §3–§5). An empty light set is the exception: it is valid, and relights with
the ambient term alone on either backend."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from station.core.imageio import read_image, write_image
from station.core.lightset import LightSet
from tests.conftest import ROOT, SMALL_CAMERA

SUBJECT = "fake://subject?width=48&height=48"
HANG_GUARD_S = 120
"""A refusal returns at once; ``--intrinsics 0,0,…`` used to spin for minutes, so the command is
stopped (and the test fails) rather than the suite hanging."""


def _station(argv: list[str]) -> subprocess.CompletedProcess:
    """``python -m station ARGV`` as a user runs it, stopped after :data:`HANG_GUARD_S`."""
    return subprocess.run(
        [sys.executable, "-m", "station", *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
        timeout=HANG_GUARD_S,
    )


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, str]:
    """A probe with its calibration, environments, light sets and a fixture, good and bad."""
    from station.drivers.environments import load_environment
    from station.drivers.fake_camera import FakeMirrorBallCamera

    d = tmp_path_factory.mktemp("values")
    camera = FakeMirrorBallCamera(width=120, height=120, env_height=64, supersample=1)
    write_image(d / "probe.exr", camera.truth.radiance)
    camera.factory_calibration().save(d / "calib.json")
    calib = json.loads((d / "calib.json").read_text())
    calib["intrinsics"]["fx"] = 0.0
    (d / "calib_fx0.json").write_text(json.dumps(calib))
    env = load_environment("sky", 32)
    write_image(d / "env.exr", env)
    env[3, 7] = -5.0
    write_image(d / "negative.exr", env)
    good = LightSet(
        np.array([[0.0, 1.0, 0.0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]]), np.ones((3, 3)), np.ones(3)
    )
    good.save(d / "three.json")
    data = json.loads((d / "three.json").read_text())
    data["power_rgb"][1] = [1.0, -2.0, 1.0]
    (d / "negative_power.json").write_text(json.dumps(data))
    data = json.loads((d / "three.json").read_text())
    data["directions"][0] = [0.0, 0.0, 0.0]
    (d / "zero_direction.json").write_text(json.dumps(data))
    data = json.loads((d / "three.json").read_text())
    data["solid_angle_sr"] = data["solid_angle_sr"][:2]
    (d / "mismatched.json").write_text(json.dumps(data))
    _fixture_with_lens_fx0(d / "fixture")
    _bracket_folder(d / "tiny_times", ["1e-300", "1/100"])
    return {"d": str(d), **{p.stem: str(p) for p in d.iterdir()}}


def _fixture_with_lens_fx0(folder) -> None:
    shutil.copytree(ROOT / "fixtures" / "demo", folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    for stream in manifest["streams"].values():
        if stream["kind"] == "subject":
            stream["intrinsics"]["fx"] = 0.0
    (folder / "manifest.json").write_text(json.dumps(manifest))


def _bracket_folder(folder, times: list[str]) -> None:
    folder.mkdir()
    for k, level in enumerate((40, 160)):
        write_image(folder / f"{k}.png", np.full((8, 8, 3), level, np.uint8))
    (folder / "times.txt").write_text("\n".join(times) + "\n")


UNWRAP = ["unwrap", "--probe", "{probe}", "--out", "{out}.exr"]
GOOD_BALL = ["--ball", "59.5,59.5,54"]
GOOD_LENS = "537,537,59.5,59.5"
RELIGHT = ["relight", "--subject", SUBJECT, "--out", "{out}.exr"]
POINTS = ["--specular", "lights"]
MERGE = ["merge", "--camera", SMALL_CAMERA, "--calib", "linear", "--out", "{out}.exr"]

REFUSALS = {
    "ball --intrinsics 0,0": (
        ["ball", "--image", "{probe}", "--intrinsics", "0,0,59.5,59.5", "--out", "{out}.json"],
        "focal lengths fx = 0, fy = 0 px must be positive",
    ),
    "calibrate --intrinsics 0,0": (
        ["calibrate", "--camera", SMALL_CAMERA, "--out", "{out}.json", "--intrinsics", "0,0,47.5,47.5"],
        "focal lengths fx = 0, fy = 0 px must be positive",
    ),
    "unwrap --intrinsics 0,0": ([*UNWRAP, *GOOD_BALL, "--intrinsics", "0,0,59.5,59.5"], "must be positive"),
    "unwrap, negative fx": ([*UNWRAP, *GOOD_BALL, "--intrinsics=-537,537,59.5,59.5"], "mirrors the image"),
    "unwrap, principal point outside": (
        [*UNWRAP, *GOOD_BALL, "--intrinsics", "537,537,500,59.5"],
        "principal point (500, 59.5) px lies outside the 120×120 image",
    ),
    "unwrap, ball outside": (
        [*UNWRAP, "--ball", "500,500,54", "--intrinsics", GOOD_LENS],
        "centre (500, 500) px lies outside the 120×120 image",
    ),
    "unwrap, ball larger than the image": (
        [*UNWRAP, "--ball", "59.5,59.5,500", "--intrinsics", GOOD_LENS],
        "radius 500 px is larger than the 120×120 image",
    ),
    "unwrap --width 1000000": (
        [*UNWRAP, *GOOD_BALL, "--intrinsics", GOOD_LENS, "--width", "1000000"],
        "1000000 texels wide is wider than the 4096 allowed",
    ),
    "unwrap, calib.json fx = 0": ([*UNWRAP, "--calib", "{calib_fx0}"], "calib_fx0.json: the lens's focal"),
    "lights, negative radiance": (
        ["lights", "--env", "{negative}", "--out", "{out}.json"],
        "negative.exr holds negative radiance down to -5, more than filter ringing",
    ),
    "relight, negative radiance": (
        [*RELIGHT, "--lights", "{three}", "--env", "{negative}"],
        "negative.exr holds negative radiance down to -5",
    ),
    "relight, negative power": (
        [*RELIGHT, "--lights", "{negative_power}", *POINTS],
        "powers must be finite and not",
    ),
    "relight, zero direction": (
        [*RELIGHT, "--lights", "{zero_direction}", *POINTS],
        "directions must be unit vectors",
    ),
    "relight, mismatched lengths": (
        [*RELIGHT, "--lights", "{mismatched}", *POINTS],
        "3 directions, 3 powers and 2 solid angles",
    ),
    "relight, more lights than allowed": (
        [*RELIGHT, "--lights", "{three}", "--max-lights", "2", *POINTS],
        "holds 3 lights, more than the 2 allowed",
    ),
    "merge --exposures 1e400": ([*MERGE, "--exposures", "1e400,1/100"], "exposure time '1e400' s must be"),
    "merge --exposures 1e-300": ([*MERGE, "--exposures", "1e-300,1/100"], "exposure time '1e-300' s must be"),
    "times.txt 1e-300": (
        ["merge", "--camera", "files://{tiny_times}", "--calib", "linear", "--out", "{out}.exr"],
        "times.txt line 1: exposure time '1e-300' s must be positive and finite, from 1e-07 s",
    ),
    "fixture fx = 0": (
        ["demo", "--fixture", "{fixture}", "--out", "{out}"],
        "the lens's focal lengths fx = 0",
    ),
}


@pytest.mark.parametrize("case", REFUSALS)
def test_values_that_cannot_be_are_refused_in_one_sentence(inputs, case, tmp_path):
    argv, message = REFUSALS[case]
    done = _station([word.format(**inputs, out=tmp_path / "out") for word in argv])
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith("station: error:") and message in lines[-1], done.stderr
    assert "Traceback" not in done.stderr and not any(
        line.startswith("station: error") for line in lines[:-1]
    )
    assert not list(tmp_path.iterdir())  # nothing written, not even part of a file


@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_a_material_that_culls_every_light_relights_with_the_ambient_term_alone(inputs, backend, tmp_path):
    from station.drivers.sources import open_subject

    lights = tmp_path / "none.json"
    made = _station(
        ["lights", "--env", inputs["env"], "--out", str(lights), "--material", "0,0,0", "--no-irradiance"]
    )
    assert made.returncode == 0 and made.stdout.startswith("0 lights"), made.stderr
    empty = LightSet.load(lights)
    assert empty.count == 0 and empty.ambient_rgb.min() > 0
    out = tmp_path / "relit.exr"
    argv = ["relight", "--subject", SUBJECT, "--lights", str(lights), "--specular", "lights"]
    done = _station([*argv, "--backend", backend, "--out", str(out)])
    assert done.returncode == 0, done.stderr
    assert "with 0 lights" in done.stdout
    relit = read_image(out)[..., :3]
    with open_subject(SUBJECT) as source:
        frame = source.read()
    lit = relit.max(axis=-1) > 0
    assert lit.sum() > 100
    # Eq. 4 with no lights: texture × k_a π ambient (k_a = 1, the default material).
    expected = frame.texture_rgb[lit] * np.pi * empty.ambient_rgb
    np.testing.assert_allclose(relit[lit], expected, rtol=1e-4)


def _ringing(path, radiance: np.ndarray) -> None:
    """``radiance`` with the filter ringing of a real HDRI: a sprinkle of texels a little below
    zero (every CC0 probe in ../shared/data has some, at most 2.5% of its mean)."""
    ringing = radiance.copy()
    ringing[::7, ::11] = -0.02 * float(np.abs(radiance).mean())
    write_image(path, ringing)


def test_an_environment_with_filter_ringing_is_read_with_the_ringing_set_to_zero(tmp_path):
    from station.drivers.environments import load_environment

    _ringing(tmp_path / "ringing.exr", load_environment("sky", 32))
    done = _station(["lights", "--env", str(tmp_path / "ringing.exr"), "--out", str(tmp_path / "l.json")])
    assert done.returncode == 0, done.stderr
    assert LightSet.load(tmp_path / "l.json").count == 128


def test_every_real_probe_is_read_though_each_holds_some_ringing(shared_data, tmp_path):
    """The real probes broke the first refusal of negative radiance: each has a little."""
    for probe in sorted((shared_data / "probes").glob("*.exr")):
        assert (read_image(probe)[..., :3] < 0).any()
        done = _station(["lights", "--env", str(probe), "--count", "16", "--out", str(tmp_path / "l.json")])
        assert done.returncode == 0, f"{probe.name}: {done.stderr}"
