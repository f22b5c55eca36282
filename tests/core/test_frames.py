"""Pixel coordinates follow OpenCV: the station's pinhole agrees with ``cv2.projectPoints``.

The station's camera frame is OpenGL's (+Y up, looking down −Z); OpenCV's is +Y down,
looking down +Z, so a point (x, y, z) here is (x, −y, −z) there.
"""

import cv2
import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import EXPOSURE_RANGE_S, Bracket, Frame, Intrinsics, parse_seconds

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


@pytest.mark.parametrize(
    "lens, message",
    [
        ((0.0, 0.0, 319.5, 239.5, 640, 480), "focal lengths fx = 0, fy = 0 px must be positive"),
        ((-800.0, 800.0, 319.5, 239.5, 640, 480), "a negative one mirrors the image"),
        ((800.0, -800.0, 319.5, 239.5, 640, 480), "must be positive"),
        ((np.nan, 800.0, 319.5, 239.5, 640, 480), "must be finite numbers"),
        ((800.0, np.inf, 319.5, 239.5, 640, 480), "must be finite numbers"),
        ((800.0, 800.0, 640.0, 239.5, 640, 480), r"principal point \(640, 239.5\) px lies outside"),
        ((800.0, 800.0, 319.5, -1.0, 640, 480), "lies outside the 640×480 image"),
        ((800.0, 800.0, 0.0, 0.0, 0, 480), "needs a whole size of at least 1×1"),
        ((800.0, 800.0, 0.0, 0.0, 640.5, 480), "needs a whole size"),
    ],
)
def test_a_lens_that_cannot_be_is_refused_where_it_is_made(lens, message):
    with pytest.raises(StationError, match=message):
        Intrinsics(*lens)
    keys = ("fx", "fy", "cx", "cy", "width", "height")
    if isinstance(lens[4], int):  # calib.json and fixtures build theirs from a dict: the same check
        with pytest.raises(StationError, match=message):
            Intrinsics.from_dict(dict(zip(keys, lens, strict=True)))


def test_the_principal_point_may_sit_anywhere_on_the_image_edge_to_edge():
    for cx, cy in ((-0.5, -0.5), (639.5, 479.5), (0.0, 479.0)):
        assert Intrinsics(800.0, 800.0, cx, cy, 640, 480).cx == cx


@pytest.mark.parametrize("text", ["1e400", "1e-300", "0", "-1/250", "20000", "1/0", "fast"])
def test_exposure_times_outside_the_stated_range_are_refused_as_written(text):
    with pytest.raises(StationError) as refused:
        parse_seconds(text)
    assert repr(text) in str(refused.value)


def test_exposure_times_inside_the_range_are_read_exactly():
    shortest, longest = EXPOSURE_RANGE_S
    assert parse_seconds("1/250") == 0.004 and parse_seconds(repr(shortest)) == shortest
    assert parse_seconds(f"{longest:g}") == longest


@pytest.mark.parametrize("seconds", [1e-300, 1e5, float("inf")])
def test_a_bracket_refuses_an_exposure_time_outside_the_range(seconds):
    frames = [
        Frame(np.zeros((2, 2, 3), np.uint8), 8, t, 1.0, 0.0, k, "x") for k, t in enumerate((1e-3, seconds))
    ]
    with pytest.raises(StationError, match="from 1e-07 s to 10000 s"):
        Bracket.of(frames)


def test_a_subject_frame_whose_mask_does_not_match_its_depth_is_refused():
    """A fixture's mask of another size went through to a broadcasting error in the loop."""
    from station.core.frames import SubjectFrame

    depth = np.ones((8, 6), np.float32)
    lens = Intrinsics(10.0, 10.0, 2.5, 3.5, 6, 8)
    with pytest.raises(StationError, match="mask of shape"):
        SubjectFrame(depth, np.zeros((8, 6, 3), np.float32), lens, 0.0, 0, "test", np.ones((4, 4), bool))
