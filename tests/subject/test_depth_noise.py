"""The depth-noise measures (plane-fit σ, outline holes, the wide-window reference normals), and
the normal methods ranked on real Kinect depth as on the fake: the default wins on both."""

import numpy as np
import pytest

from station.core.frames import Intrinsics, SubjectFrame
from station.core.imageio import read_image
from station.drivers.fake_subject import FakeSubject
from station.report.accuracy import angle_deg, subject_interior
from station.subject.depth_noise import (
    plane_fit_sigma,
    reference_normals,
    sigma_by_depth,
    silhouette_holes,
)
from station.subject.normals import NORMAL_METHODS, NormalsSettings, NormalsStage

KINECT = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
"""The person frames' camera.xml."""


def test_plane_fit_sigma_matches_a_least_squares_fit_per_window():
    rng = np.random.default_rng(3)
    depth = 1.0 + 0.01 * rng.standard_normal((12, 14)) + 0.002 * np.arange(14)[None, :]
    depth[2, 9] = np.nan
    window = 5
    sigma = plane_fit_sigma(depth, window)
    r = window // 2
    dv, du = np.mgrid[-r : r + 1, -r : r + 1]
    design = np.column_stack([np.ones(window * window), du.ravel(), dv.ravel()])
    for row in range(12):
        for col in range(14):
            patch = depth[row - r : row + r + 1, col - r : col + r + 1]
            if row < r or col < r or patch.shape != (window, window) or np.isnan(patch).any():
                assert np.isnan(sigma[row, col])
                continue
            _, residual, _, _ = np.linalg.lstsq(design, patch.ravel(), rcond=None)
            np.testing.assert_allclose(
                sigma[row, col], np.sqrt(residual[0] / (window * window - 3)), rtol=1e-6
            )


def test_a_tilted_plane_has_no_residual_and_white_noise_gives_its_sigma():
    yy, xx = np.mgrid[0:60, 0:80].astype(np.float64)
    plane = 2.0 + 0.01 * xx - 0.02 * yy
    assert np.nanmax(plane_fit_sigma(plane)) < 1e-7
    noisy = plane + 0.003 * np.random.default_rng(0).standard_normal(plane.shape)
    sigma, count = sigma_by_depth(noisy, np.array([0.0, 10.0]))
    assert count[0] == (60 - 6) * (80 - 6) and 0.97 < sigma[0] / 0.003 < 1.03


def test_silhouette_holes_counts_the_outline_next_to_no_reading():
    subject = np.zeros((10, 10), bool)
    subject[3:7, 3:7] = True
    hole = np.zeros_like(subject)
    hole[3:7, 2] = True  # a hole band down the left side only
    assert silhouette_holes(subject, hole) == pytest.approx(4 / 12)  # 12 outline pixels, 4 on the left


def test_reference_normals_of_a_plane_are_its_normal():
    k = Intrinsics(100.0, 100.0, 29.5, 24.5, 60, 50)
    rays = k.view_rays()
    normal = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    # the plane n·P = −1 m: along a ray r, P = t r with t = −1 / (n·r), and z-depth = t · (−r_z)
    depth = (-1.0 / (rays @ normal)) * -rays[..., 2]
    reference = reference_normals(depth, k)
    inside = np.all(np.isfinite(reference), axis=-1)
    assert inside.sum() == (60 - 14) * (50 - 14)
    # a plane's depth is 1 / (linear in pixels), so a box average of it bends by ~0.01° here
    assert angle_deg(reference[inside], normal).max() < 0.02


def _ranking(errors: dict[str, float]) -> list[str]:
    return sorted(errors, key=errors.__getitem__)


def _fake_errors(**view: float) -> dict[str, float]:
    """Median angle of each method to the fake's truth over its interior, with its Kinect noise."""
    source = FakeSubject(noise=True, motion=False, **view)
    frame = source.read()
    inner = subject_interior(frame.mask, source.truth.part)
    errors = {}
    for name in NORMAL_METHODS:
        normals = NormalsStage(NormalsSettings(name, backend="numpy"))(frame)
        good = inner & normals.valid
        errors[name] = float(np.median(angle_deg(normals.normals[good], source.truth.normals[good])))
    return errors


def test_the_methods_rank_the_same_on_real_kinect_depth_as_on_the_fake(shared_data):
    """Median angle: on real frames (0, 4, 8) to the 15 px integral-image reference, on the fake to
    its truth, as the loop sees it (512², 1.3 m) and as the Kinect saw the person (640×480, 525 px,
    0.9 m). Measured: real four 21.9°, eight 18.6°, adaptive 19.5°, smoothed 5.2°; fake four 34.4°,
    eight 24.6°, adaptive 25.2°, smoothed 1.8°; fake as the Kinect 17.8°, 11.2°, 12.0°, 0.86°."""
    real: dict[str, list[float]] = {name: [] for name in NORMAL_METHODS}
    for path in sorted((shared_data / "person").glob("*_depth.png"))[::4]:
        metres = read_image(path)[..., 0].astype(np.float64) / 1000.0
        depth = np.where((metres > 0) & (metres < 1.5), metres, np.nan)
        reference = reference_normals(depth, KINECT)
        frame = SubjectFrame(depth, np.ones((480, 640, 3), np.float32), KINECT, 0.0, 0, "person")
        for name in NORMAL_METHODS:
            normals = NormalsStage(NormalsSettings(name, backend="numpy"))(frame)
            both = normals.valid & np.all(np.isfinite(reference), axis=-1)
            real[name].append(float(np.median(angle_deg(normals.normals[both], reference[both]))))
    real_ranking = _ranking({name: float(np.median(values)) for name, values in real.items()})
    assert real_ranking == _ranking(_fake_errors())
    assert real_ranking == _ranking(_fake_errors(width=640, height=480, focal_px=525.0, distance_m=0.9))
    assert real_ranking[0] == NormalsSettings().method == "smoothed"
    assert np.median(real["smoothed"]) < 8.0 < 15.0 < min(np.median(real[n]) for n in ("four", "eight"))
