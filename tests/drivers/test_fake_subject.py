"""The fake subject: depth, normals and mask agree with the quadrics they come from."""

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.imageio import read_image
from station.drivers.fake_subject import (
    BODY,
    BODY_CENTRE_M,
    DISPARITY_STEP,
    GRAZING_COSINE,
    HEAD_PIVOT,
    FakeSubject,
)
from station.report.accuracy import angle_deg
from station.subject.depth_noise import sigma_by_depth, sigma_over_z2, silhouette_holes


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


def test_noise_follows_the_depth_squared_model_in_disparity_steps_with_holes_at_grazing_angles():
    clean = FakeSubject(noise=False, motion=False).read()
    noisy_source = FakeSubject(noise=True, motion=False, seed=5)
    noisy = noisy_source.read()
    both = np.isfinite(noisy.depth_m) & clean.mask
    z = clean.depth_m[both].astype(np.float64)
    scaled = (noisy.depth_m[both] - z) / z**2
    # Gaussian σ = noise_scale · z², then rounding to disparity steps of DISPARITY_STEP · z²
    expected = np.hypot(noisy_source.noise_scale, DISPARITY_STEP / np.sqrt(12))
    assert 0.95 < scaled.std() / expected < 1.05
    inverse = 1.0 / (noisy.depth_m[both].astype(np.float64) * DISPARITY_STEP)
    np.testing.assert_allclose(inverse, np.round(inverse), atol=2e-3)  # float32 depth
    holes = clean.mask & ~np.isfinite(noisy.depth_m)
    rays = clean.intrinsics.view_rays()
    cosine = np.abs(np.sum(noisy_source.truth.normals * rays, axis=-1))
    np.testing.assert_array_equal(holes, clean.mask & (cosine < GRAZING_COSINE))


def _real_frames(shared_data) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each person frame's depth in metres on the person (depth < 1.5 m, as their masks; NaN
    elsewhere), and where the sensor gave no reading."""
    frames = []
    for path in sorted((shared_data / "person").glob("*_depth.png")):
        metres = read_image(path)[..., 0].astype(np.float64) / 1000.0
        frames.append((np.where((metres > 0) & (metres < 1.5), metres, np.nan), metres == 0))
    return frames


KINECT_VIEW = {"width": 640, "height": 480, "focal_px": 525.0, "distance_m": 0.9}
"""The fake seen as the person frames are: their lens and about their distance."""


def test_noise_and_holes_match_the_real_kinect_frames(shared_data):
    """σ(z) from 7×7 plane-fit residuals, in 5 cm depth bins, within FACTOR of the real frames'
    (the fake seen through their lens at their distance), σ / z² (the structured-light model's
    constant) too at the fake's own 1.3 m, and the outline ringed by holes as theirs is.
    Measured: real 0.74, 0.87, 0.92 mm at 0.75–0.9 m, fake 0.80, 0.86, 1.00 mm; σ / z² real
    1.24e-3 /m (frames 1.22–1.29e-3), fake 1.29e-3 /m; outline holes real 0.997, fake 1.0."""
    factor = 1.25
    real = _real_frames(shared_data)
    assert len(real) == 10
    edges = np.round(np.arange(0.75, 1.05, 0.05), 2)
    real_sigma, real_count = zip(*(sigma_by_depth(z, edges) for z, _ in real), strict=True)
    near = FakeSubject(noise=True, motion=False, **KINECT_VIEW).read().depth_m.astype(np.float64)
    fake_sigma, fake_count = sigma_by_depth(near, edges)
    both = (np.min(real_count, axis=0) > 1000) & (fake_count > 1000)
    assert both.sum() >= 2
    ratio = fake_sigma[both] / np.median(real_sigma, axis=0)[both]
    assert np.all((1 / factor < ratio) & (ratio < factor))
    real_k = np.median([sigma_over_z2(z) for z, _ in real])
    source = FakeSubject(noise=True, motion=False)
    fake = source.read().depth_m.astype(np.float64)
    assert 1 / factor < sigma_over_z2(fake) / real_k < factor
    real_holes = np.median([silhouette_holes(np.isfinite(z), hole) for z, hole in real])
    on_body = np.isfinite(source.truth.normals[..., 0])
    fake_holes = silhouette_holes(np.isfinite(fake), on_body & np.isnan(fake))
    assert real_holes > 0.95 and fake_holes > 0.95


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


@pytest.mark.parametrize("options", [{"width": 4}, {"fps": 0.0}, {"distance_m": 0.3}])
def test_bad_settings_are_refused(options):
    with pytest.raises(StationError):
        FakeSubject(**options)
