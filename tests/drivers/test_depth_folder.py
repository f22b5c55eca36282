"""files://DIR as a subject: depth frames paired with texture and mask by name, the lens from
camera.xml, the depth scale from subject.toml or the URI (never a silent guess), pace and loop."""

from __future__ import annotations

import dataclasses
import logging

import cv2
import numpy as np
import pytest

from station.cli import main
from station.core.errors import EndOfStream, StationError
from station.core.imageio import read_image, write_image
from station.drivers.depth_folder import DepthFolder
from station.drivers.fake_subject import FakeSubject
from station.drivers.sources import open_source, open_subject
from station.loop.pipeline import Pipeline
from station.loop.settings import Settings


def _write_lens(path, k) -> None:
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("intrinsic", np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]], np.float64))
    storage.release()


def _folder(tmp_path, frames: int = 2, *, unit_m: float = 0.001, lens_per_frame: bool = False):
    """A folder of fake-subject frames stored as a Kinect stores them: 16-bit depth in units of
    ``unit_m``, an 8-bit sRGB texture and a mask; returns the folder and the true depths."""
    fake = FakeSubject(width=64, height=48, distance_m=1.2)
    truths = []
    for k in range(frames):
        frame = fake.read()
        stored = np.where(frame.mask, np.round(frame.depth_m / unit_m), 0).astype(np.uint16)
        write_image(tmp_path / f"{k:04d}_depth.png", stored)
        texture = np.clip(frame.texture_rgb ** (1 / 2.2) * 255, 0, 255).astype(np.uint8)
        write_image(tmp_path / f"{k:04d}.png", texture)
        write_image(tmp_path / f"{k:04d}_mask.png", frame.mask.astype(np.uint8) * 255)
        _write_lens(tmp_path / (f"{k:04d}_camera.xml" if lens_per_frame else "camera.xml"), fake.intrinsics)
        truths.append(np.where(frame.mask, stored * unit_m, np.nan))
    return tmp_path, truths, fake.intrinsics


def test_frames_pair_by_name_with_the_folder_scale_and_lens(tmp_path):
    folder, truths, lens = _folder(tmp_path, unit_m=0.0001)
    (folder / "subject.toml").write_text("depth_scale = 0.0001\n")
    source = open_subject(f"files://{folder}")
    for truth in truths:
        frame = source.read()
        np.testing.assert_allclose(frame.depth_m, truth, rtol=1e-6)
        assert frame.intrinsics == lens
        assert frame.texture_rgb.shape == (*truth.shape, 3) and 0.0 < frame.texture_rgb.max() <= 1.0
    with pytest.raises(EndOfStream):
        source.read()


def test_the_uri_scale_wins_over_the_folder_and_a_lens_per_frame_serves(tmp_path):
    folder, truths, _ = _folder(tmp_path, frames=1, lens_per_frame=True)
    (folder / "subject.toml").write_text("depth_scale = 0.01\n")
    frame = open_subject(f"files://{folder}?depth_scale=0.001").read()
    np.testing.assert_allclose(frame.depth_m, truths[0], rtol=1e-6)


def test_millimetres_are_taken_only_when_nothing_else_fits_and_said(tmp_path, caplog):
    folder, truths, _ = _folder(tmp_path, frames=1)
    with caplog.at_level(logging.WARNING):
        frame = DepthFolder(str(folder)).read()
    np.testing.assert_allclose(frame.depth_m, truths[0], rtol=1e-6)
    assert "read as millimetres" in caplog.text and "subject.toml" in caplog.text


def test_unscaled_depth_that_could_be_metres_is_refused(tmp_path):
    folder, _, _ = _folder(tmp_path, frames=1, unit_m=0.1)  # readings of about 12: metres or not?
    with pytest.raises(StationError, match=r"integer depth .* with no unit: give its metres per unit"):
        DepthFolder(str(folder))


def test_loop_starts_again_and_numbers_frames_on(tmp_path):
    folder, _, _ = _folder(tmp_path, frames=2)
    source = open_subject(f"files://{folder}?loop=1&depth_scale=0.001")
    sequences = [source.read().sequence for _ in range(5)]
    assert sequences == [0, 1, 2, 3, 4]


def test_pace_plays_frames_at_the_asked_rate(tmp_path):
    folder, _, _ = _folder(tmp_path, frames=1)
    source = open_subject(f"files://{folder}?pace=20&loop=1&depth_scale=0.001")
    assert source.paced
    stamps = [source.read().timestamp_s for _ in range(4)]
    assert np.median(np.diff(stamps)) == pytest.approx(0.05, abs=0.02)


def test_a_depth_folder_is_a_subject_for_station_record(tmp_path):
    folder, _, _ = _folder(tmp_path, frames=1)
    assert isinstance(open_source(f"files://{folder}?depth_scale=0.001"), DepthFolder)


@pytest.mark.parametrize(
    "setup, uri_tail, message",
    [
        (lambda f: (f / "camera.xml").unlink(), "?depth_scale=0.001", "no camera.xml"),
        (lambda f: (f / "subject.toml").write_text("depth_scale = 'mm'\n"), "", "is not a number of metres"),
        (lambda f: (f / "subject.toml").write_text("scale = 1\n"), "", "has no setting 'scale'"),
        (lambda f: (f / "subject.toml").write_text("depth_scale = \n"), "", "is not valid TOML"),
        (lambda f: None, "?depth_scale=-1", "must be positive"),
        (lambda f: None, "?pace=-3", "pace=-3.0 must be frames per second"),
        (lambda f: None, "?gain=2", "has no option 'gain'"),
    ],
)
def test_bad_folders_are_refused_in_one_sentence(tmp_path, setup, uri_tail, message):
    folder, _, _ = _folder(tmp_path, frames=1)
    setup(folder)
    with pytest.raises(StationError, match=message):
        open_subject(f"files://{folder}{uri_tail}").read()


def test_a_folder_without_depth_frames_is_refused(tmp_path):
    with pytest.raises(StationError, match="no depth frames"):
        DepthFolder(str(tmp_path))
    with pytest.raises(StationError, match="does not exist"):
        DepthFolder(str(tmp_path / "none"))


def test_real_kinect_frames_relight_live_with_the_normals_of_station_normals(shared_data, tmp_path, capsys):
    person = shared_data / "person"
    assert (
        main(
            ["run", "--subject", f"files://{person}", "--camera", "replay://fixtures/demo", "--wall", "null:"]
        )
        == 0
    )
    assert "10 relit" in capsys.readouterr().out
    out = tmp_path / "normals.exr"
    frame0 = person / "0000000000"
    assert (
        main(
            [
                "normals",
                "--depth",
                f"{frame0}_depth.png",
                "--depth-scale",
                "0.001",
                "--intrinsics",
                f"{frame0}_camera.xml",
                "--mask",
                f"{frame0}_mask.jpg",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    written = read_image(out)
    live = Pipeline(None, Settings()).normals(open_subject(f"files://{person}").read())
    np.testing.assert_array_equal(written[..., 3] > 0.5, live.valid)
    np.testing.assert_allclose(written[..., :3][live.valid], live.normals[live.valid], atol=1e-6)


def test_a_unit_ten_times_finer_than_millimetres_is_refused_not_guessed(tmp_path):
    folder, _, _ = _folder(tmp_path, frames=1, unit_m=0.0002)  # TUM RGB-D's 1/5000 m
    with pytest.raises(StationError, match=r"with no unit: give its metres per unit"):
        DepthFolder(str(folder))


def test_a_blank_first_frame_does_not_decide_the_unit(tmp_path):
    folder, truths, _ = _folder(tmp_path, frames=2)
    write_image(folder / "0000_depth.png", np.zeros(truths[0].shape, np.uint16))
    source = DepthFolder(str(folder))
    assert source.depth_scale == 0.001 and not source.read().mask.any()


def test_a_frames_own_lens_wins_over_the_folders(tmp_path):
    folder, _, lens = _folder(tmp_path, frames=1, lens_per_frame=True)
    _write_lens(folder / "camera.xml", dataclasses.replace(lens, fx=2 * lens.fx, fy=2 * lens.fy))
    assert open_subject(f"files://{folder}?depth_scale=0.001").read().intrinsics == lens


def test_errors_name_the_folders_own_way_of_giving_the_scale(tmp_path):
    folder, _, _ = _folder(tmp_path, frames=1)
    write_image(folder / "0000_depth.exr", np.full((48, 64), 2743.0, np.float32))
    (folder / "0000_depth.png").unlink()
    with pytest.raises(StationError, match=r"too far for metres .* give \?depth_scale="):
        open_subject(f"files://{folder}").read()
