"""Normal methods against the fake subject's analytic normals, and their stiff cases.

Errors are means over the subject's interior: off the silhouette ring and off the creases
where two ellipsoids meet (there the true normal jumps, and any stencil straddles it).
Measured (this machine): clean four 0.036°, eight 0.047°, adaptive 0.036°, smoothed 1.09°; on
the fake Kinect noise four 36.9°, eight 26.6°, adaptive 27.2°, smoothed 2.77° (``station bench normals``).
"""

import numpy as np
import pytest

from station.core.frames import Intrinsics, SubjectFrame
from station.core.imageio import read_image, write_image
from station.drivers.fake_subject import FakeSubject
from station.report.accuracy import angle_deg, subject_interior
from station.subject.normals import (
    NORMAL_METHODS,
    NormalsSettings,
    NormalsStage,
    bilateral_depth,
    bilateral_depth_reference,
)
from tests.conftest import run_station


def _subject_error(method: str, noise: bool) -> float:
    subject = FakeSubject(noise=noise, motion=False)
    frame = subject.read()
    normals = NormalsStage(NormalsSettings(method, backend="numpy"))(frame)
    inner = subject_interior(frame.mask, subject.truth.part) & normals.valid
    return float(angle_deg(normals.normals[inner], subject.truth.normals[inner]).mean())


@pytest.mark.parametrize("method", ["four", "eight", "adaptive"])
def test_clean_depth_gives_the_analytic_normals(method):
    assert _subject_error(method, noise=False) <= 0.1


def test_smoothing_brings_sensor_noise_under_three_degrees():
    assert _subject_error("four", noise=True) > 20  # DESIGN.md: every 3×3 stencil fails on noise
    assert _subject_error("smoothed", noise=True) <= 3.0


def test_opencv_bilateral_matches_the_float64_reference():
    frame = FakeSubject(noise=True, motion=False).read()
    z = np.where(frame.mask, frame.depth_m, np.nan).astype(np.float64)
    fast, reference = bilateral_depth(z), bilateral_depth_reference(z)
    np.testing.assert_allclose(fast[frame.mask], reference[frame.mask], rtol=1e-6)
    assert np.all(np.isnan(fast[~frame.mask]))


def _frame(depth: np.ndarray, focal: float = 100.0) -> SubjectFrame:
    h, w = depth.shape
    return SubjectFrame(
        depth, np.ones((h, w, 3), np.float32), Intrinsics(focal, focal, w / 2, h / 2, w, h), 0, 0, "t"
    )


@pytest.mark.stability
@pytest.mark.parametrize("method", list(NORMAL_METHODS))
def test_millimetres_give_the_same_normals_as_metres(method):
    yy, xx = np.mgrid[0:40, 0:40]
    metres = (1.0 + 0.004 * xx + 0.002 * yy + 0.0001 * (xx - 20) ** 2).astype(np.float64)
    a = NormalsStage(NormalsSettings(method, backend="numpy"))(_frame(metres)).normals
    b = NormalsStage(NormalsSettings(method, backend="numpy"))(_frame(metres * 1000)).normals
    np.testing.assert_allclose(a, b, atol=1e-5)


@pytest.mark.stability
@pytest.mark.parametrize("method", list(NORMAL_METHODS))
def test_a_ninety_degree_fold_keeps_each_face_and_stays_finite(method):
    """Two planes meeting at 90° (a roof ridge along the image's vertical), 1 m away."""
    k = Intrinsics(100.0, 100.0, 20.0, 20.0, 40, 40)
    x = (np.arange(40) - 20.0) / 100.0  # ray slope per column (OpenCV: pixel centres at integers)
    # The faces z = -(1 - |X|) meet at X = 0: depth d with X = x d gives d = 1 / (1 + |x|).
    depth = np.repeat((1.0 / (1.0 + np.abs(x)))[None, :], 40, axis=0)
    normals = NormalsStage(NormalsSettings(method, backend="numpy"))(
        SubjectFrame(depth, np.ones((40, 40, 3), np.float32), k, 0, 0, "t")
    )
    assert normals.valid.all() and np.all(np.isfinite(normals.normals))
    # Depth falls away from the ridge, so the faces turn towards the middle.
    left, right = np.array([1.0, 0.0, 1.0]) / np.sqrt(2), np.array([-1.0, 0.0, 1.0]) / np.sqrt(2)
    # Smoothing reaches 6 px, across the ridge and into the mirrored image border.
    m = 8 if method == "smoothed" else 2
    e = 8 if method == "smoothed" else 0
    assert angle_deg(normals.normals[5:35, e : 20 - m], left).max() < 0.05  # float32 normals
    assert angle_deg(normals.normals[5:35, 20 + m : 40 - e], right).max() < 0.05


def test_adaptive_takes_four_neighbours_where_the_surface_is_smooth():
    _, xx = np.mgrid[0:30, 0:30]
    plane = _frame((1.0 + 0.003 * xx).astype(np.float64))
    inner = (slice(1, -1), slice(1, -1))  # on the border a neighbour is missing: eight there
    np.testing.assert_array_equal(
        NormalsStage(NormalsSettings("adaptive", backend="numpy"))(plane).normals[inner],
        NormalsStage(NormalsSettings("four", backend="numpy"))(plane).normals[inner],
    )


@pytest.mark.stability
@pytest.mark.parametrize("method", list(NORMAL_METHODS))
def test_missing_and_bad_depth_and_islands_have_no_normal(method):
    depth = np.full((16, 16), 1.0, np.float64)
    depth[3, 3], depth[5, 5], depth[7, 7], depth[9, 9] = np.inf, -1.0, 0.0, np.nan
    depth[12:, :] = np.nan
    depth[14, 8] = 1.0  # a single-pixel island
    normals = NormalsStage(NormalsSettings(method, backend="numpy"))(_frame(depth))
    for r, c in [(3, 3), (5, 5), (7, 7), (9, 9), (14, 8)]:
        assert not normals.valid[r, c]
    assert np.all(np.isfinite(normals.normals[normals.valid])) and normals.valid[1, 1]


def _frame_like(depth: np.ndarray, k: Intrinsics) -> SubjectFrame:
    return SubjectFrame(depth, np.ones((*depth.shape, 3), np.float32), k, 0, 0, "t")


def test_station_normals_reads_millimetre_png_and_writes_the_map(tmp_path):
    subject = FakeSubject(width=128, height=128, motion=False)
    frame = subject.read()
    depth_png = tmp_path / "depth.png"
    write_image(depth_png, np.where(frame.mask, frame.depth_m * 1000, 0).round().astype(np.uint16))
    k = frame.intrinsics
    out = tmp_path / "normals.exr"
    argv = ["normals", "--depth", str(depth_png), "--intrinsics", f"{k.fx},{k.fy},{k.cx},{k.cy}"]
    result = run_station([*argv, "--depth-scale", "0.001", "--method", "eight", "--out", str(out)])
    assert result.returncode == 0, result.stderr
    written = read_image(out)
    assert written.shape == (128, 128, 4)
    valid = written[..., 3] > 0.5
    millimetres = read_image(depth_png)[..., 0].astype(np.float64)
    same = NormalsStage(NormalsSettings("eight", backend="numpy"))(
        _frame_like(np.where(millimetres > 0, millimetres / 1000, np.nan), k)
    )
    np.testing.assert_array_equal(valid, same.valid)
    assert valid.sum() > 0.9 * frame.mask.sum()
    np.testing.assert_allclose(np.linalg.norm(written[valid][:, :3], axis=1), 1.0, atol=1e-5)
    bad = run_station([*argv, "--method", "nine", "--out", str(out)])
    assert bad.returncode == 2 and "--method: invalid choice: 'nine'" in bad.stderr


def test_four_neighbour_normals_match_the_analytic_ones():
    subject = FakeSubject()
    frame = subject.read()
    normals = NormalsStage(NormalsSettings("four", backend="numpy"))(frame)
    assert np.array_equal(normals.valid, frame.mask)  # silhouette pixels get a normal too
    error = angle_deg(normals.normals[frame.mask], subject.truth.normals[frame.mask])
    assert np.median(error) < 0.1
    assert np.percentile(error, 95) < 1.0


def test_a_depth_step_does_not_tilt_the_normals_on_either_side():
    k = Intrinsics(100.0, 100.0, 16.0, 16.0, 32, 32)
    depth = np.full((32, 32), 1.0, np.float32)
    depth[:, 16:] = 2.0  # a 1 m step between two fronto-parallel planes
    frame = SubjectFrame(depth, np.ones((32, 32, 3), np.float32), k, 0.0, 0, "test")
    normals = NormalsStage(NormalsSettings("four", edge_threshold=0.05, backend="numpy"))(frame)
    assert normals.valid.all()
    # plane normals face the camera: +Z in the camera frame, everywhere, step included
    np.testing.assert_allclose(normals.normals[..., 2], 1.0, atol=1e-6)


def test_isolated_pixels_have_no_normal():
    k = Intrinsics(100.0, 100.0, 4.0, 4.0, 8, 8)
    depth = np.full((8, 8), np.nan, np.float32)
    depth[4, 4] = 1.0
    frame = SubjectFrame(depth, np.ones((8, 8, 3), np.float32), k, 0.0, 0, "test")
    for method in NORMAL_METHODS:
        assert not NormalsStage(NormalsSettings(method, backend="numpy"))(frame).valid.any()
