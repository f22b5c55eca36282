"""A pinhole lens from an OpenCV FileStorage file (``camera.xml`` / ``.yml``), as OpenCV's
calibration tools and the Kinect frames of ``../shared/data/person`` store it.

The file's 3×3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] is read under the first of
``LENS_NODES`` it holds. Its numbers keep OpenCV's pixel convention, which is the station's:
the principal point is in pixels with the centre of pixel (column i, row j) at (i, j).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from station.core.atomic import atomic_path
from station.core.errors import StationError
from station.core.frames import Intrinsics, check_lens

__all__ = ["LENS_NODES", "read_lens_file", "write_lens_file"]

LENS_NODES = ("intrinsic", "camera_matrix", "cameraMatrix", "K")
"""Names under which OpenCV tools store the camera matrix."""


def read_lens_file(path: str | Path) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) in pixels from the camera matrix of an OpenCV FileStorage file."""
    if not Path(path).is_file():
        raise StationError(f"lens file {path} does not exist")
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):  # OpenCV's parser raises either on a file it cannot parse
        raise StationError(f"{path} is not an OpenCV FileStorage file (XML or YAML)") from None
    try:
        if not storage.isOpened():
            raise StationError(f"{path} is not an OpenCV FileStorage file (XML or YAML)")
        matrix = None
        for name in LENS_NODES:
            node = storage.getNode(name)
            if not node.empty():
                matrix = node.mat()
                break
    finally:
        storage.release()
    if matrix is None or matrix.shape != (3, 3):
        raise StationError(f"{path} holds no 3×3 camera matrix under any of {', '.join(LENS_NODES)}")
    k = np.asarray(matrix, np.float64)
    lens = (float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))
    try:
        check_lens(*lens)
    except StationError as error:
        raise StationError(f"the camera matrix in {path}: {error}") from None
    return lens


def write_lens_file(path: str | Path, lens: Intrinsics) -> None:
    """Store ``lens`` as OpenCV's tools do (``intrinsic``, with the image size), whole or not at all."""
    with atomic_path(path) as tmp:
        storage = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_XML)
        matrix = np.array([[lens.fx, 0.0, lens.cx], [0.0, lens.fy, lens.cy], [0.0, 0.0, 1.0]])
        storage.write(LENS_NODES[0], matrix)
        storage.write("image_width", lens.width)
        storage.write("image_height", lens.height)
        storage.release()
