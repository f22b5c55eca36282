"""Pixel coordinates follow OpenCV: the station's pinhole agrees with ``cv2.projectPoints``.

The station's camera frame is OpenGL's (+Y up, looking down −Z); OpenCV's is +Y down,
looking down +Z, so a point (x, y, z) here is (x, −y, −z) there.
"""

import cv2
import numpy as np

from station.core.frames import Intrinsics

LENS = Intrinsics(812.5, 790.25, 331.7, 236.2, 640, 480)


def _opencv_pixels(points: np.ndarray, k: Intrinsics) -> np.ndarray:
    matrix = np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])
    opencv_frame = points.reshape(-1, 3) * np.array([1.0, -1.0, -1.0])
    pixels, _ = cv2.projectPoints(opencv_frame, np.zeros(3), np.zeros(3), matrix, np.zeros(5))
    return pixels.reshape(*points.shape[:-1], 2)


def test_project_agrees_with_cv2_project_points():
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500), -rng.uniform(0.5, 5, 500)])
    np.testing.assert_allclose(LENS.project(points), _opencv_pixels(points, LENS), atol=1e-6)


def test_pixel_centres_are_integers_in_view_rays_and_back_project():
    rays = LENS.view_rays()
    columns, rows = np.meshgrid(np.arange(LENS.width), np.arange(LENS.height))
    expected = np.stack([columns, rows], axis=-1).astype(np.float64)
    np.testing.assert_allclose(_opencv_pixels(rays, LENS), expected, atol=1e-6)
    np.testing.assert_allclose(LENS.project(rays), expected, atol=1e-6)
    depth = np.full((LENS.height, LENS.width), 2.5)
    np.testing.assert_allclose(_opencv_pixels(LENS.back_project(depth), LENS), expected, atol=1e-6)
    # The principal point's own pixel looks straight down the optical axis.
    centred = Intrinsics(500.0, 500.0, 3.0, 2.0, 7, 5)
    np.testing.assert_allclose(centred.view_rays()[2, 3], [0.0, 0.0, -1.0], atol=1e-12)
