"""The rig file: OpenCV's extrinsics as they are, checked when loaded, and saved whole."""

from __future__ import annotations

import json

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.rig import Pose, Rig, RigCamera, load_rig, save_rig


def _looking_at_origin(name: str, azimuth: float, distance_m: float = 2.0) -> RigCamera:
    """A camera on a ring at ``azimuth``, level, looking at the world origin (OpenCV axes: +Y down)."""
    centre = np.array([distance_m * np.sin(azimuth), 0.0, -distance_m * np.cos(azimuth)])
    forward = -centre / np.linalg.norm(centre)
    down = np.array([0.0, -1.0, 0.0])
    right = np.cross(down, forward)
    rotation = np.stack([right, down, forward])
    return RigCamera(
        name,
        Intrinsics(500.0, 500.0, 319.5, 239.5, 640, 480),
        Pose.checked(rotation, -rotation @ centre, name),
    )


def _rig(count: int = 4) -> Rig:
    cameras = tuple(_looking_at_origin(f"cam{k}", 2 * np.pi * k / count) for k in range(count))
    virtual = RigCamera("virtual", Intrinsics(600.0, 600.0, 255.5, 255.5, 512, 512), cameras[0].pose)
    return Rig(cameras, virtual, np.array([-0.5, -1.0, -0.5]), np.array([0.5, 1.0, 0.5]))


def test_a_world_point_projects_as_opencv_projects_it():
    import cv2

    camera = _rig().cameras[1]
    points = np.array([[0.1, -0.2, 0.05], [0.0, 0.0, 0.0], [-0.3, 0.4, 0.2]])
    rvec, _ = cv2.Rodrigues(camera.pose.rotation)
    expected, _ = cv2.projectPoints(points, rvec, camera.pose.translation, camera.matrix, None)
    np.testing.assert_allclose(camera.project(points), expected[:, 0], atol=1e-9)
    assert camera.project(np.zeros(3)) == pytest.approx([319.5, 239.5])


def test_rays_leave_the_camera_centre_through_their_pixels():
    camera = _rig().cameras[2]
    centre, rays = camera.rays_world()
    np.testing.assert_allclose(centre, camera.pose.centre_m)
    pixels = camera.project(centre + 1.5 * rays[::97, ::131])
    xs, ys = camera.intrinsics.pixel_centres()
    np.testing.assert_allclose(pixels, np.stack([xs, ys], -1)[::97, ::131], atol=1e-9)


def test_a_rig_round_trips_with_paths_relative_to_its_file(tmp_path):
    rig = _rig()
    cameras = tuple(
        RigCamera(
            c.name,
            c.intrinsics,
            c.pose,
            (0.1, -0.02, 0.0, 0.0, 0.001),
            tmp_path / c.name / "bg.png",
            str(tmp_path / c.name),
        )
        for c in rig.cameras
    )
    rig = Rig(cameras, rig.virtual, rig.volume_min_m, rig.volume_max_m)
    save_rig(rig, tmp_path / "rig.json")
    stored = json.loads((tmp_path / "rig.json").read_text())
    assert stored["cameras"][0]["background"] == "cam0/bg.png" and stored["cameras"][0]["frames"] == "cam0"
    loaded = load_rig(tmp_path / "rig.json")
    assert [c.name for c in loaded.cameras] == ["cam0", "cam1", "cam2", "cam3"]
    for a, b in zip(loaded.cameras, rig.cameras, strict=True):
        np.testing.assert_allclose(a.pose.rotation, b.pose.rotation)
        assert a.intrinsics == b.intrinsics and a.distortion == b.distortion
        assert a.background == tmp_path / a.name / "bg.png"
    assert loaded.camera("cam2").name == "cam2"


def _edited(tmp_path, edit) -> str:
    save_rig(_rig(), tmp_path / "rig.json")
    data = json.loads((tmp_path / "rig.json").read_text())
    edit(data)
    (tmp_path / "rig.json").write_text(json.dumps(data))
    return str(tmp_path / "rig.json")


def _set(path: list, value):
    def edit(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return edit


@pytest.mark.parametrize(
    "edit, message",
    [
        (_set(["cameras", 1, "R"], [[1, 0, 0], [0, 1, 0], [0, 0, 0]]), "'cam1': R is singular"),
        (_set(["cameras", 2, "R"], [[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "'cam2': R is a mirror"),
        (_set(["cameras", 0, "R"], [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]), "R is not orthonormal"),
        (_set(["cameras", 0, "t"], [0, 0]), "R must be 3×3 and t 3 values"),
        (_set(["cameras", 0, "t"], [0, "x", 0]), "must be numbers"),
        (lambda d: d["cameras"][3].pop("K"), "camera 'cam3' has no K"),
        (lambda d: d["cameras"].pop(), None),
        (lambda d: d["cameras"].__setitem__(slice(1, None), []), "at least 2 cameras, not 1"),
        (lambda d: d.__setitem__("cameras", []), "lists no cameras"),
        (_set(["cameras", 1, "name"], "cam0"), "names camera 'cam0' more than once"),
        (_set(["cameras", 0, "K"], [[500, 0, 900], [0, 500, 240], [0, 0, 1]]), "principal point"),
        (_set(["cameras", 0, "K"], [[500, 0, 300], [0, 500, 240], [0, 1, 1]]), "K must be"),
        (_set(["cameras", 0, "distortion"], [0.1, 0.2, 0.3]), "distortion takes 4, 5, 8, 12, 14"),
        (_set(["virtual", "distortion"], [0.1, 0, 0, 0]), "virtual camera is a pinhole"),
        (_set(["volume_m", "min"], [1, 1, 1]), "volume_m is empty"),
        (_set(["volume_m", "min"], [0, 0, "a"]), "corners must be numbers"),
        (lambda d: d.pop("volume_m"), "no volume_m"),
        (lambda d: d.pop("virtual"), "no virtual camera"),
        (_set(["virtual", "t"], [0, 0, -10]), "lies behind the virtual camera"),
        (_set(["virtual", "t"], [5, 0, 2]), "virtual camera does not see the rig's volume_m"),
        (_set(["version"], 2), "has version 2"),
    ],
)
def test_bad_rig_files_get_one_sentence(tmp_path, edit, message):
    path = _edited(tmp_path, edit)
    if message is None:
        assert len(load_rig(path).cameras) == 3  # a rig of three cameras is still a rig
        return
    with pytest.raises(StationError, match=message) as caught:
        load_rig(path)
    assert "\n" not in str(caught.value) and str(path) in str(caught.value)
