"""The fake subject: depth, normals and mask agree with the quadrics they come from."""

import numpy as np
import pytest

from station.core.errors import StationError
from station.drivers.fake_subject import BODY, BODY_CENTRE_M, HEAD_PIVOT, FakeSubject
from station.report.accuracy import angle_deg


def test_depth_points_lie_on_their_ellipsoids():
    """Back-projected depth satisfies the quadric of each pixel's part, independently of the ray caster."""
    subject = FakeSubject(motion=False)
    frame = subject.read()
    points = frame.intrinsics.back_project(frame.depth_m.astype(np.float64))
    part = subject.truth.part
    for k, piece in enumerate(BODY):
        on = part == k
        if not on.any():
            continue
        local = (points[on] - BODY_CENTRE_M - np.asarray(piece.centre)) / np.asarray(piece.radii)
        np.testing.assert_allclose(np.linalg.norm(local, axis=-1), 1.0, atol=2e-4)


def test_mask_is_exactly_where_depth_exists():
    frame = FakeSubject().read()
    assert frame.depth_m.dtype == np.float32 and frame.texture_rgb.dtype == np.float32
    assert frame.depth_m.shape == (512, 512) and frame.texture_rgb.shape == (512, 512, 3)
    np.testing.assert_array_equal(frame.mask, np.isfinite(frame.depth_m))
    assert 0.2 < frame.mask.mean() < 0.8
    assert np.all(frame.texture_rgb[~frame.mask] == 0)


def test_analytic_normals_match_the_surface_of_the_depth_map():
    subject = FakeSubject()
    frame = subject.read()
    normals = subject.truth.normals.astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(normals[frame.mask], axis=-1), 1.0, atol=1e-5)
    p = frame.intrinsics.back_project(frame.depth_m.astype(np.float64))
    tangent_u = p[1:-1, 2:] - p[1:-1, :-2]
    tangent_v = p[:-2, 1:-1] - p[2:, 1:-1]
    n = np.cross(tangent_u, tangent_v)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    inner = subject.truth.part[1:-1, 1:-1]
    smooth = (inner >= 0) & np.all(
        [np.roll(subject.truth.part, s, axis=a)[1:-1, 1:-1] == inner for s in (1, -1) for a in (0, 1)], axis=0
    )
    error = angle_deg(n[smooth], normals[1:-1, 1:-1][smooth])
    assert np.median(error) < 0.1
    assert np.percentile(error, 99) < 2.0
    # normals face the camera
    assert np.all(np.sum(normals[frame.mask] * -p[frame.mask], axis=-1) > 0)


def test_noise_follows_the_depth_squared_model_and_holes_sit_at_grazing_angles():
    clean = FakeSubject(noise=False, motion=False).read()
    noisy_source = FakeSubject(noise=True, motion=False, seed=5)
    noisy = noisy_source.read()
    both = np.isfinite(noisy.depth_m) & clean.mask
    scaled = (noisy.depth_m - clean.depth_m)[both] / (noisy_source.noise_scale * clean.depth_m[both] ** 2)
    assert 0.95 < scaled.std() < 1.05
    holes = clean.mask & ~np.isfinite(noisy.depth_m)
    assert holes.any()
    rays = clean.intrinsics.view_rays()
    cosine = np.abs(np.sum(noisy_source.truth.normals * rays, axis=-1))
    assert cosine[holes].max() < 0.2


def test_motion_moves_the_subject_and_can_be_turned_off():
    moving = FakeSubject(motion=True)
    first = moving.read()
    for _ in range(20):
        later = moving.read()
    assert not np.array_equal(first.mask, later.mask)
    still = FakeSubject(motion=False)
    a, b = still.read(), still.read()
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    assert b.sequence == a.sequence + 1


def test_head_pivot_lies_inside_the_neck():
    neck = next(p for p in BODY if p.name == "neck")
    assert np.all(np.abs(HEAD_PIVOT - np.asarray(neck.centre)) <= np.asarray(neck.radii))


@pytest.mark.parametrize("options", [{"width": 4}, {"fps": 0.0}])
def test_bad_settings_are_refused(options):
    with pytest.raises(StationError):
        FakeSubject(**options)
