"""hull:// as a subject: the fake rig and a rig folder on disk give the body's depth in the
virtual camera, within the hull's own excess; bad rigs and empty captures get one sentence."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from station.core.errors import EndOfStream, StationError
from station.core.imageio import read_image, write_image
from station.core.rig import load_rig
from station.drivers.fake_rig import FakeRig, write_rig_folder
from station.loop.subjects import open_source, open_subject

SMALL = {"width": 160, "height": 120, "virtual_size": 128, "motion": False}
SMALL_URI = "&".join(f"{k}={int(v) if isinstance(v, bool) else v}" for k, v in SMALL.items())


def _depth_error_mm(depth: np.ndarray, truth) -> tuple[float, float]:
    """The hull's mean excess in front of the body (mm) and the body pixels it misses (share)."""
    both = truth.mask & np.isfinite(depth)
    excess = (truth.depth_m[both] - depth[both]) * 1e3
    return float(np.mean(excess)), float((truth.mask & ~np.isfinite(depth)).sum() / truth.mask.sum())


@pytest.mark.parametrize("views", [4, 8, 16])
def test_the_fake_rig_gives_the_body_within_the_hulls_excess(views):
    with open_subject(f"hull://fake?views={views}&{SMALL_URI}") as subject:
        frame = subject.read()
        truth = subject.captures.truth
    assert frame.intrinsics == subject.stage.rig.virtual.intrinsics
    excess_mm, missed = _depth_error_mm(frame.depth_m, truth)
    assert missed < 0.02
    assert -2.0 < excess_mm < {4: 60.0, 8: 25.0, 16: 15.0}[views]  # the hull lies in front of the body
    covers = np.isfinite(frame.depth_m)
    assert frame.texture_rgb[covers].max() > 0 and not frame.texture_rgb[~covers].any()


def test_a_rig_folder_on_disk_gives_what_the_fake_gives(tmp_path):
    fake = FakeRig(views=4, **SMALL)
    path = write_rig_folder(fake, tmp_path / "rig", captures=2)
    direct = open_subject(f"hull://fake?views=4&{SMALL_URI}").read()
    with open_subject(f"hull://{path}") as subject:
        first = subject.read()
        assert subject.read().sequence == 1
        with pytest.raises(EndOfStream):
            subject.read()
    np.testing.assert_array_equal(np.isfinite(first.depth_m), np.isfinite(direct.depth_m))
    np.testing.assert_allclose(first.depth_m, direct.depth_m, atol=1e-6, equal_nan=True)
    assert isinstance(open_source(f"hull://{path}?loop=1"), type(open_subject(f"hull://{path}")))


def _rig_folder(tmp_path) -> tuple[str, dict]:
    path = write_rig_folder(FakeRig(views=4, **SMALL), tmp_path / "rig", captures=1)
    return str(path), json.loads(path.read_text())


def _rewrite(path: str, data: dict) -> None:
    with open(path, "w") as out:
        json.dump(data, out)


def test_a_camera_whose_frames_are_missing_is_named(tmp_path):
    path, data = _rig_folder(tmp_path)
    data["cameras"][2]["frames"] = "nowhere"
    _rewrite(path, data)
    with pytest.raises(StationError, match=r"rig camera 'cam02': its frames folder .*nowhere does not exist"):
        open_subject(f"hull://{path}")


def test_frame_folders_of_different_lengths_are_refused(tmp_path):
    path, _ = _rig_folder(tmp_path)
    write_image(
        tmp_path / "rig" / "cam01" / "000009.png", read_image(tmp_path / "rig" / "cam01" / "000000.png")
    )
    with pytest.raises(StationError, match=r"different numbers of captures .*cam01 2"):
        open_subject(f"hull://{path}")


def test_a_plate_of_the_wrong_size_names_both_sizes(tmp_path):
    path, _ = _rig_folder(tmp_path)
    write_image(tmp_path / "rig" / "cam03" / "background.png", np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(
        StationError, match=r"'cam03': background plate .* is 80×60, not the camera's calibrated 160×120"
    ):
        open_subject(f"hull://{path}")


def test_a_singular_rotation_is_refused_by_the_rig_file(tmp_path):
    path, data = _rig_folder(tmp_path)
    data["cameras"][1]["R"] = [[1, 0, 0], [0, 0, 0], [0, 0, 1]]
    _rewrite(path, data)
    with pytest.raises(StationError, match="'cam01': R is singular"):
        open_subject(f"hull://{path}")


def test_a_first_capture_that_shows_nobody_is_refused_and_a_later_one_is_empty(tmp_path, caplog):
    path, _ = _rig_folder(tmp_path)
    rig = load_rig(path)
    for camera in rig.cameras:  # the plate itself as the capture: nobody in any view
        write_image(tmp_path / "rig" / camera.name / "000000.png", read_image(camera.background))
    with pytest.raises(StationError, match="the silhouette is empty in every one of the 4 views"):
        open_subject(f"hull://{path}").read()
    fake = FakeRig(views=4, **SMALL)
    folder = write_rig_folder(fake, tmp_path / "later", captures=2)
    for camera in load_rig(folder).cameras:
        write_image(folder.parent / camera.name / "000001.png", read_image(camera.background))
    with open_subject(f"hull://{folder}") as subject, caplog.at_level(logging.WARNING):
        assert subject.read().mask.any()
        empty = subject.read()
    assert not empty.mask.any() and "relighting an empty frame" in caplog.text


@pytest.mark.parametrize(
    "uri, message",
    [
        ("hull://", "names no rig file"),
        ("hull://fake?views=1", "use at least 2"),
        ("hull://fake?method=paint", "method"),
        ("hull://fake?blend=x", "is not a whole number"),
        ("hull://fake?colour=1", "has no option 'colour'; it takes backend, blend, .*method"),
        ("hull://missing.json", "rig file missing.json does not exist"),
    ],
)
def test_bad_hull_uris_get_one_sentence(uri, message):
    with pytest.raises(StationError, match=message) as caught:
        open_subject(uri).read()
    assert "\n" not in str(caught.value)


def test_unknown_subject_schemes_list_the_hull_too():
    with pytest.raises(StationError, match=r"subject URIs start with .*files://.*hull://"):
        open_subject("v4l2:///dev/video0")


def test_one_view_that_shows_nobody_is_named(tmp_path):
    path, _ = _rig_folder(tmp_path)
    camera = load_rig(path).camera("cam01")
    write_image(tmp_path / "rig" / "cam01" / "000000.png", read_image(camera.background))
    with pytest.raises(
        StationError, match=r"the silhouette is empty in cam01 of the 4 views, so there is no hull"
    ):
        open_subject(f"hull://{path}").read()


def test_a_named_plate_that_is_missing_is_said_so(tmp_path):
    path, data = _rig_folder(tmp_path)
    data["cameras"][0]["background"] = "cam00/nope.png"
    _rewrite(path, data)
    with pytest.raises(StationError, match=r"'cam00': its background plate .*nope.png does not exist"):
        open_subject(f"hull://{path}")
