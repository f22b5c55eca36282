"""Lens intrinsics from OpenCV FileStorage files, as OpenCV writes them and the Kinect frames hold them."""

import cv2
import numpy as np
import pytest

from station.core.errors import StationError
from station.core.lens_file import read_lens_file


@pytest.mark.parametrize("suffix", [".xml", ".yml"])
@pytest.mark.parametrize("name", ["intrinsic", "camera_matrix"])
def test_the_camera_matrix_that_opencv_writes_is_read_back(tmp_path, suffix, name):
    path = str(tmp_path / f"camera{suffix}")
    storage = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    storage.write(name, np.array([[612.25, 0, 319.5], [0, 611.75, 239.25], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.zeros((1, 5)))
    storage.release()
    assert read_lens_file(path) == (612.25, 611.75, 319.5, 239.25)


def test_the_kinect_frames_camera_xml(shared_data):
    assert read_lens_file(shared_data / "person" / "0000000000_camera.xml") == (525.0, 525.0, 320.0, 240.0)


def test_a_missing_file_is_refused(tmp_path):
    with pytest.raises(StationError, match="does not exist"):
        read_lens_file(tmp_path / "camera.xml")


def test_a_file_that_is_not_filestorage_is_refused(tmp_path):
    path = tmp_path / "camera.xml"
    path.write_text("fx = 525\n")
    with pytest.raises(StationError, match="not an OpenCV FileStorage file"):
        read_lens_file(path)


@pytest.mark.parametrize(
    "matrix, message",
    [
        (np.eye(4), "no 3×3 camera matrix"),
        (np.array([[0.0, 0, 320], [0, 525, 240], [0, 0, 1]]), "must be positive"),
    ],
)
def test_a_file_without_a_usable_camera_matrix_is_refused(tmp_path, matrix, message):
    path = str(tmp_path / "camera.xml")
    storage = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    storage.write("intrinsic", matrix)
    storage.release()
    with pytest.raises(StationError, match=message):
        read_lens_file(path)


def test_a_file_with_other_nodes_only_is_refused(tmp_path):
    path = str(tmp_path / "camera.xml")
    storage = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    storage.write("R", np.eye(3)[:2])
    storage.release()
    with pytest.raises(StationError, match="no 3×3 camera matrix"):
        read_lens_file(path)
