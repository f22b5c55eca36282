"""``station normals`` and ``station relight`` on depth files: what they refuse (one sentence, exit 2),
intrinsics from an OpenCV camera.xml, ``--mask``, and a tone-mapped JPEG from ``relight --out x.jpg``."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from station.cli import main
from station.core.imageio import read_image, write_image
from station.drivers.environments import load_environment
from station.drivers.fake_subject import FakeSubject

SIZE = 64


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    """A small fake frame as a millimetre PNG, its texture, lens (numbers and camera.xml) and lights."""
    frame = FakeSubject(width=SIZE, height=SIZE, motion=False).read()
    k = frame.intrinsics
    paths = {name: str(tmp_path / name) for name in ("mm.png", "colour.png", "camera.xml", "lights.json")}
    write_image(paths["mm.png"], np.where(frame.mask, frame.depth_m * 1000, 0).round().astype(np.uint16))
    colour = (np.clip(frame.texture_rgb, 0, 1) * 65535).astype(np.uint16)
    write_image(paths["colour.png"], colour)
    storage = cv2.FileStorage(paths["camera.xml"], cv2.FILE_STORAGE_WRITE)
    storage.write("intrinsic", np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]], np.float64))
    storage.release()
    write_image(tmp_path / "env.exr", load_environment("sky", 32))
    argv = ["lights", "--env", str(tmp_path / "env.exr"), "--count", "16", "--out", paths["lights.json"]]
    assert main(argv) == 0
    paths["lens"] = f"{k.fx},{k.fy},{k.cx},{k.cy}"
    paths["dir"] = str(tmp_path)
    return paths


def _normals(files: dict[str, str], depth: str, *extra: str) -> int:
    out = str(Path(files["dir"]) / "n.exr")
    return main(["normals", "--depth", depth, "--intrinsics", files["lens"], *extra, "--out", out])


def test_a_colour_image_is_not_depth(files, capsys):
    assert _normals(files, files["colour.png"], "--depth-scale", "0.001") == 2
    assert "is a colour image" in capsys.readouterr().err


def test_an_8_bit_image_is_not_depth(files, capsys):
    mask = str(Path(files["dir"]) / "mask.png")
    write_image(mask, np.full((SIZE, SIZE, 1), 255, np.uint8))
    assert _normals(files, mask, "--depth-scale", "0.001") == 2
    assert "is an 8-bit image, not depth" in capsys.readouterr().err


def test_millimetres_without_a_depth_scale_are_refused_not_read_as_metres(files, capsys):
    assert _normals(files, files["mm.png"]) == 2
    error = capsys.readouterr().err
    assert "--depth-scale" in error and "millimetres" in error and error.count("\n") == 1
    assert _normals(files, files["mm.png"], "--depth-scale", "0.001") == 0


def test_a_float_depth_too_far_for_metres_is_refused(files, capsys):
    exr = str(Path(files["dir"]) / "mm.exr")
    write_image(exr, read_image(files["mm.png"]).astype(np.float32))
    assert _normals(files, exr) == 2
    assert "too far for metres" in capsys.readouterr().err
    assert _normals(files, exr, "--depth-scale", "0.001") == 0


def test_intrinsics_from_an_opencv_camera_xml_match_the_numbers(files, tmp_path):
    by_numbers, by_file = tmp_path / "a.exr", tmp_path / "b.exr"
    common = ["normals", "--depth", files["mm.png"], "--depth-scale", "0.001", "--backend", "numpy"]
    assert main([*common, "--intrinsics", files["lens"], "--out", str(by_numbers)]) == 0
    assert main([*common, "--intrinsics", files["camera.xml"], "--out", str(by_file)]) == 0
    np.testing.assert_array_equal(read_image(by_numbers), read_image(by_file))


def test_a_missing_lens_file_is_one_sentence(files, capsys):
    files = {**files, "lens": str(Path(files["dir"]) / "nowhere.xml")}
    assert _normals(files, files["mm.png"], "--depth-scale", "0.001") == 2
    assert "lens file" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["normals"], ["relight"], ["ball"], ["unwrap"], ["calibrate"]])
def test_every_intrinsics_option_states_the_pixel_convention(command, capsys):
    with pytest.raises(SystemExit):
        main([*command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "camera.xml" in text and "centre of pixel (i, j) at (i, j)" in text


def _relight(files: dict[str, str], out: str, *extra: str) -> int:
    depth = ["--depth", files["mm.png"], "--depth-scale", "0.001", "--intrinsics", files["camera.xml"]]
    lights = ["--lights", files["lights.json"], "--specular", "lights", "--backend", "numpy"]
    return main(["relight", *depth, *lights, *extra, "--out", out])


def test_relight_to_a_jpeg_writes_the_tone_mapped_image_not_linear_data(files, tmp_path):
    assert _relight(files, str(tmp_path / "r.exr")) == 0
    assert _relight(files, str(tmp_path / "r.jpg")) == 0
    preview = read_image(tmp_path / "r.png").astype(np.float64)  # the tone-mapped PNG beside the EXR
    jpeg = read_image(tmp_path / "r.jpg")
    assert jpeg.dtype == np.uint8 and jpeg.shape == preview.shape
    assert np.mean(np.abs(jpeg - preview)) < 3.0  # JPEG's loss only


def test_relight_refuses_an_output_it_cannot_write_faithfully(files, tmp_path, capsys):
    assert _relight(files, str(tmp_path / "r.tif")) == 2
    assert "must be an EXR (linear) or a PNG or JPEG" in capsys.readouterr().err


def test_relight_mask_keeps_only_the_subject(files, tmp_path):
    mask = np.zeros((SIZE, SIZE, 1), np.uint8)
    mask[:, : SIZE // 2] = 250  # a JPEG-like white: above half range
    mask[:, SIZE // 2 :] = 3  # JPEG ringing near black: not the subject
    write_image(tmp_path / "mask.png", mask)
    assert _relight(files, str(tmp_path / "all.exr")) == 0
    assert _relight(files, str(tmp_path / "half.exr"), "--mask", str(tmp_path / "mask.png")) == 0
    whole, half = read_image(tmp_path / "all.exr"), read_image(tmp_path / "half.exr")
    assert np.all(half[:, SIZE // 2 :] == 0)
    left = np.any(half[:, : SIZE // 2] > 0, axis=-1)
    assert left.sum() > 0.9 * np.any(whole[:, : SIZE // 2] > 0, axis=-1).sum()


def test_a_mask_of_another_size_is_refused(files, tmp_path, capsys):
    write_image(tmp_path / "mask.png", np.full((SIZE + 1, SIZE, 1), 255, np.uint8))
    assert _relight(files, str(tmp_path / "r.exr"), "--mask", str(tmp_path / "mask.png")) == 2
    assert "not the depth's" in capsys.readouterr().err
