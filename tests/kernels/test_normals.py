"""``kernels/normals.cl`` on the OpenCL platform in use (PoCL here) against the float64 numpy stencils.

Stated tolerance: where both give a normal, components within 5e-5 (float32 over a 1 m
baseline of a few millimetres); the masks agree exactly, except that ``adaptive`` may
choose the other stencil where the curvature sits at its threshold (float32 against
float64), where it must then agree with that stencil.
"""

import numpy as np
import pytest

from station.core.frames import Intrinsics, SubjectFrame
from station.drivers.fake_subject import FakeSubject
from station.subject.normals import NormalsSettings, NormalsStage

TOLERANCE = 5e-5


def _compare(frame: SubjectFrame, method: str) -> None:
    kernel = NormalsStage(NormalsSettings(method, backend="opencl"))(frame)
    reference = NormalsStage(NormalsSettings(method, backend="numpy"))(frame)
    np.testing.assert_array_equal(kernel.valid, reference.valid)
    assert np.all(np.isnan(kernel.normals[~kernel.valid]))
    both = kernel.valid
    if method == "adaptive":
        four = NormalsStage(NormalsSettings("four", backend="numpy"))(frame).normals[both]
        eight = NormalsStage(NormalsSettings("eight", backend="numpy"))(frame).normals[both]
        near = lambda a: np.all(np.abs(kernel.normals[both] - a) <= TOLERANCE, axis=-1)  # noqa: E731
        assert np.all(near(four) | near(eight))
        assert near(reference.normals[both]).mean() > 0.99
    else:
        np.testing.assert_allclose(kernel.normals[both], reference.normals[both], atol=TOLERANCE)
    np.testing.assert_allclose(kernel.points_m, reference.points_m, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("method", ["four", "eight", "adaptive", "smoothed"])
@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noisy"])
def test_kernel_matches_the_reference_on_the_fake_subject(method, noise):
    _compare(FakeSubject(noise=noise, motion=False).read(), method)


@pytest.mark.stability
@pytest.mark.parametrize("method", ["four", "eight", "adaptive"])
def test_kernel_handles_borders_odd_widths_bad_depth_and_islands(method):
    """37 columns (not a multiple of the 8 lanes), depth up to the image's edge, and the stiff cases."""
    rng = np.random.default_rng(5)
    height, width = 23, 37
    yy, xx = np.mgrid[0:height, 0:width]
    depth = (1.0 + 0.01 * xx + 0.005 * yy + 0.002 * rng.standard_normal((height, width))).astype(np.float32)
    depth[3, 3], depth[5, 5], depth[7, 7], depth[9, 9] = np.inf, -1.0, 0.0, np.nan
    depth[15:, 10:20] = np.nan
    depth[18, 14] = 1.2  # a single-pixel island
    depth[:, 30:] += 0.5  # a depth step
    k = Intrinsics(60.0, 60.0, width / 2, height / 2, width, height)
    frame = SubjectFrame(depth, np.ones((height, width, 3), np.float32), k, 0.0, 0, "t")
    _compare(frame, method)
    assert not NormalsStage(NormalsSettings(method, backend="opencl"))(frame).valid[18, 14]


def test_no_depth_at_all_gives_no_normals():
    k = Intrinsics(60.0, 60.0, 8.0, 8.0, 16, 16)
    frame = SubjectFrame(
        np.full((16, 16), np.nan, np.float32), np.ones((16, 16, 3), np.float32), k, 0.0, 0, "t"
    )
    normals = NormalsStage(NormalsSettings("eight", backend="opencl"))(frame)
    assert not normals.valid.any() and np.all(np.isnan(normals.normals))
