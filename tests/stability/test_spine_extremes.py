"""Stiff and extreme inputs to the spine's stages: each ends finite or in a clear error."""

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Bracket, Frame, Intrinsics, SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import HdrImage
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeSettings, MergeStage
from station.probe.unwrap import EnvmapSettings, UnwrapStage
from station.subject.normals import NormalsSettings, NormalsStage
from station.subject.relight import RelightSettings, RelightStage

SMALL = {"width": 64, "height": 64, "env_height": 32, "supersample": 1}


def _bracket_of(codes, exposures, bits=10):
    return Bracket.of(
        [
            Frame(np.full((4, 4, 3), c, np.uint16), bits, t, 1.0, 0.0, k, "test")
            for k, (c, t) in enumerate(zip(codes, exposures, strict=True))
        ]
    )


@pytest.fixture
def merge():
    return MergeStage(FakeMirrorBallCamera(**SMALL).factory_calibration().response)


def test_all_saturated_bracket_gives_a_flagged_finite_lower_bound(merge):
    hdr = merge(_bracket_of([1023, 1023, 1023], [1e-4, 1e-3, 1e-2]))
    assert hdr.saturated.all() and not hdr.dark.any()
    assert np.all(np.isfinite(hdr.radiance)) and np.all(hdr.radiance > 0)


def test_all_black_bracket_gives_a_flagged_finite_upper_bound(merge):
    """Code 0 everywhere: flagged dark, radiance 0 (what the longest frame read), the upper bound
    in the variance."""
    hdr = merge(_bracket_of([0, 0, 0], [1e-4, 1e-3, 1e-2]))
    assert hdr.dark.all() and not hdr.saturated.any()
    assert np.all(hdr.radiance == 0) and np.all(np.isfinite(hdr.variance)) and np.all(hdr.variance > 0)


@pytest.mark.parametrize("code", [1, 2, 3, 5])
def test_codes_under_the_noise_floor_are_flagged_dark_not_divided(code):
    """Codes 1–5 of a real 10-bit camera are read noise and rounding: flagged dark, keeping the
    longest frame's reading, and an upper bound (the variance's root) at least that reading;
    never a speckle from a ratio of such codes."""
    calibration = FakeMirrorBallCamera(**SMALL).factory_calibration()
    for backend in ("numpy", "opencl"):
        stage = MergeStage(calibration.response, calibration.noise, MergeSettings(backend=backend))
        hdr = stage(_bracket_of([code, code, code], [1e-4, 1e-3, 1e-2]))
        assert hdr.dark.all()
        reading = calibration.response.table[code] / 1e-2
        np.testing.assert_allclose(hdr.radiance[0, 0], reading, rtol=1e-5)
        assert np.all(np.sqrt(hdr.variance[0, 0]) >= reading * (1 - 1e-6))


def test_single_exposure_merges_to_the_inverse_response(merge):
    hdr = merge(_bracket_of([500], [1e-3]))
    expected = merge.response.table[500] / 1e-3
    np.testing.assert_allclose(hdr.radiance[0, 0], expected, rtol=1e-6)


@pytest.mark.parametrize("d_over_r", [1.5, 1000.0])
def test_unwrap_stays_finite_from_a_close_ball_to_a_distant_one(d_over_r):
    camera = FakeMirrorBallCamera(**SMALL, radius_m=0.05, distance_m=0.05 * d_over_r)
    t = camera.truth
    env = UnwrapStage(t.ball, t.intrinsics, EnvmapSettings(72, 36))(
        HdrImage(t.radiance, t.radiance < 0, t.radiance < 0, 0)
    )
    assert np.all(np.isfinite(env.radiance))
    assert env.valid.mean() > 0.8


def test_a_ball_touching_the_frame_edge_marks_the_lost_directions_invalid():
    camera = FakeMirrorBallCamera(**SMALL, offset_px=(20.0, 0.0))  # the ball's right edge leaves the image
    t = camera.truth
    env = UnwrapStage(t.ball, t.intrinsics, EnvmapSettings(72, 36))(
        HdrImage(t.radiance, t.radiance < 0, t.radiance < 0, 0)
    )
    centred = FakeMirrorBallCamera(**SMALL).truth
    reference = UnwrapStage(centred.ball, centred.intrinsics, EnvmapSettings(72, 36))
    assert env.valid.sum() < reference.valid.sum()
    assert np.all(np.isfinite(env.radiance))


def _plane(depth):
    h, w = depth.shape
    return SubjectFrame(
        depth, np.ones((h, w, 3), np.float32), Intrinsics(50.0, 50.0, w / 2, h / 2, w, h), 0.0, 0, "t"
    )


def test_inf_negative_and_zero_depth_are_treated_as_no_depth():
    depth = np.full((16, 16), 1.0, np.float32)
    depth[3, 3], depth[5, 5], depth[7, 7], depth[9, 9] = np.inf, -1.0, 0.0, np.nan
    normals = NormalsStage(NormalsSettings(backend="numpy"))(_plane(depth))
    for r, c in [(3, 3), (5, 5), (7, 7), (9, 9)]:
        assert not normals.valid[r, c]
    assert np.all(np.isfinite(normals.normals[normals.valid]))


def test_millimetre_depth_gives_the_same_normals_as_metres():
    """Normals are scale-free: a depth map in millimetres must not change them."""
    yy, xx = np.mgrid[0:32, 0:32]
    metres = (1.0 + 0.01 * xx + 0.005 * yy).astype(np.float32)
    a = NormalsStage(NormalsSettings(backend="numpy"))(_plane(metres)).normals
    b = NormalsStage(NormalsSettings(backend="numpy"))(_plane(metres * 1000)).normals
    np.testing.assert_allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("shininess", [0.0, 1.0, 1e4])
def test_extreme_phong_exponents_stay_finite(shininess):
    frame = _plane(np.full((8, 8), 1.0, np.float32))
    normals = NormalsStage(NormalsSettings(backend="numpy"))(frame)
    lights = LightSet(np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]), np.ones((2, 3)), np.ones(2))
    relit = RelightStage(Material(ks=1.0, shininess=shininess), RelightSettings(backend="numpy"))(
        frame, normals, lights
    )
    assert np.all(np.isfinite(relit.linear_rgb))


def test_no_lights_gives_only_ambient():
    frame = _plane(np.full((8, 8), 1.0, np.float32))
    none = LightSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), ambient_rgb=np.full(3, 0.5))
    relit = RelightStage(Material(ka=1.0), RelightSettings(backend="numpy"))(
        frame, NormalsStage(NormalsSettings(backend="numpy"))(frame), none
    )
    np.testing.assert_allclose(relit.linear_rgb, np.pi * 0.5, rtol=1e-6)


def test_zero_attenuation_constant_is_refused():
    with pytest.raises(StationError, match="divides by zero"):
        Material(attenuation_k=0.0)
