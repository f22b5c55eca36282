"""The spine's stages against the fakes' ground truth."""

import numpy as np
import pytest

from station.core.envmap import latlong_directions, latlong_solid_angles, sample_latlong
from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.core.lightset import LightSet, irradiance
from station.core.material import Material
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.hdr.merge import HdrImage, MergeStage
from station.lighting.lights import LightsStage
from station.probe.unwrap import EnvironmentMap, UnwrapStage
from station.report.accuracy import angle_deg
from station.subject.normals import NormalsStage
from station.subject.relight import RelightStage
from station.subject.tonemap import MID_GREY, auto_exposure, srgb8_exact, tonemap_srgb8

PROBE = {"width": 160, "height": 160, "env_height": 128, "supersample": 2}
BRACKET = (1 / 120000, 1 / 7500, 1 / 480, 1 / 30)
TWO_STOPS = (1 / 64, 1 / 16, 1 / 4)  # the calibration bracket: 3 exposures, 2 stops apart


@pytest.mark.parametrize("noise, median_tol", [(False, 0.005), (True, 0.025)])
def test_merge_recovers_true_radiance_with_honest_variance(noise, median_tol):
    """Noise-free the error is 10-bit quantisation; with noise it is shot noise, and the variance says so."""
    camera = FakeMirrorBallCamera(**PROBE, noise=noise, bits=10)
    calibration = camera.factory_calibration()
    hdr = MergeStage(calibration.response, calibration.noise)(camera.capture_bracket(TWO_STOPS))
    truth = camera.truth.radiance
    measured = ~(hdr.saturated | hdr.dark)
    assert measured.mean() > 0.98
    relative = np.abs(hdr.radiance - truth)[measured] / truth[measured]
    assert np.median(relative) < median_tol
    if noise:
        z = (hdr.radiance - truth)[measured] / np.sqrt(hdr.variance[measured])
        assert 0.85 < z.std() < 1.2


def test_merge_flags_a_sun_saturated_in_every_exposure_with_a_lower_bound():
    camera = FakeMirrorBallCamera(**PROBE, noise=False, sun=1e6)
    hdr = MergeStage(camera.factory_calibration().response)(camera.capture_bracket((1 / 480, 1 / 30)))
    assert hdr.saturated.any()
    assert np.all(np.isfinite(hdr.radiance)) and np.all(hdr.radiance > 0)
    truth = camera.truth.radiance
    assert np.all(hdr.radiance[hdr.saturated] <= truth[hdr.saturated] * 1.001)  # a lower bound


def test_merge_refuses_a_bracket_of_the_wrong_bit_depth():
    camera = FakeMirrorBallCamera(**PROBE, bits=12)
    stage = MergeStage(FakeMirrorBallCamera(**PROBE, bits=10).factory_calibration().response)
    with pytest.raises(StationError, match="12-bit codes but the calibration is for 10-bit"):
        stage(camera.capture_bracket((1 / 100,)))


def test_unwrap_of_true_radiance_gives_the_true_environment():
    camera = FakeMirrorBallCamera(**PROBE, env="panels", noise=False)
    t = camera.truth
    stage = UnwrapStage(t.ball, t.intrinsics, 180, 90)
    env = stage(HdrImage(t.radiance, np.zeros(t.radiance.shape, bool), np.zeros(t.radiance.shape, bool), 0))
    expected = sample_latlong(t.environment, latlong_directions(180, 90))
    cone = np.arccos(np.clip(latlong_directions(180, 90) @ t.ball.axis, -1, 1))
    away = cone > t.ball.blind_cone_half_angle_rad + np.radians(25)  # keep off the magnified rim
    error = np.abs(env.radiance - expected)[away] / np.maximum(expected[away], 1e-3)
    assert np.median(error) < 0.01
    # the blind cone is flagged and filled with something finite
    blind = cone < t.ball.blind_cone_half_angle_rad * 0.9
    assert not env.valid[blind].any() and env.valid[~blind & away].all()
    assert np.all(np.isfinite(env.radiance))


def test_unwrap_refuses_a_probe_of_the_wrong_size():
    t = FakeMirrorBallCamera(**PROBE).truth
    stage = UnwrapStage(t.ball, t.intrinsics)
    small = np.zeros((10, 10, 3), np.float32)
    with pytest.raises(StationError, match="probe image is 10×10"):
        stage(HdrImage(small, small > 0, small > 0, 0))


def _env(radiance):
    height, width = radiance.shape[:2]
    return EnvironmentMap(radiance, np.ones((height, width), bool), latlong_solid_angles(width, height), 0)


@pytest.mark.parametrize("count", [16, 144, 256])
def test_lat_long_lights_conserve_energy_and_approximate_irradiance(count):
    radiance = FakeMirrorBallCamera(**PROBE, env="sky", sun=1e5).truth.environment
    env = _env(radiance)
    lights = LightsStage("latlong", count)(env)
    assert abs(lights.count - count) <= count * 0.15
    total = (radiance.astype(np.float64) * env.solid_angle_sr[..., None]).sum(axis=(0, 1))
    np.testing.assert_allclose(lights.power_rgb.sum(axis=0), total, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(lights.directions, axis=1), 1.0, atol=1e-12)
    normals = latlong_directions(16, 8).reshape(-1, 3)
    all_pixels = LightSet(
        latlong_directions(*radiance.shape[1::-1]).reshape(-1, 3),
        (radiance.astype(np.float64) * env.solid_angle_sr[..., None]).reshape(-1, 3),
        env.solid_angle_sr.reshape(-1),
    )
    reference = irradiance(all_pixels, normals)
    error = np.sqrt(np.mean((irradiance(lights, normals) - reference) ** 2)) / np.sqrt(np.mean(reference**2))
    assert error < (0.05 if count >= 144 else 0.15)


def test_light_sets_round_trip_through_json(tmp_path):
    env = _env(FakeMirrorBallCamera(**PROBE, env="panels").truth.environment)
    lights = LightsStage("latlong", 32)(env)
    lights.save(tmp_path / "lights.json")
    again = LightSet.load(tmp_path / "lights.json")
    np.testing.assert_array_equal(again.power_rgb, lights.power_rgb)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(StationError, match="not a version-1 station light set"):
        LightSet.load(tmp_path / "bad.json")


def test_lights_refuse_non_finite_maps_and_bad_settings():
    radiance = np.ones((8, 16, 3), np.float32)
    radiance[0, 0] = np.nan
    with pytest.raises(StationError, match="NaN or inf"):
        LightsStage("latlong", 8)(_env(radiance))
    with pytest.raises(StationError, match="unknown light sampler"):
        LightsStage("random", 8)
    with pytest.raises(StationError, match="light count 0"):
        LightsStage("latlong", 0)


def test_four_neighbour_normals_match_the_analytic_ones():
    subject = FakeSubject()
    frame = subject.read()
    normals = NormalsStage()(frame)
    assert np.array_equal(normals.valid, frame.mask)  # silhouette pixels get a normal too
    error = angle_deg(normals.normals[frame.mask], subject.truth.normals[frame.mask])
    assert np.median(error) < 0.1
    assert np.percentile(error, 95) < 1.0


def test_a_depth_step_does_not_tilt_the_normals_on_either_side():
    k = Intrinsics(100.0, 100.0, 16.0, 16.0, 32, 32)
    depth = np.full((32, 32), 1.0, np.float32)
    depth[:, 16:] = 2.0  # a 1 m step between two fronto-parallel planes
    frame = SubjectFrame(depth, np.ones((32, 32, 3), np.float32), k, 0.0, 0, "test")
    normals = NormalsStage(edge_threshold=0.05)(frame)
    assert normals.valid.all()
    # plane normals face the camera: +Z in the camera frame, everywhere, step included
    np.testing.assert_allclose(normals.normals[..., 2], 1.0, atol=1e-6)


def test_isolated_pixels_have_no_normal():
    k = Intrinsics(100.0, 100.0, 4.0, 4.0, 8, 8)
    depth = np.full((8, 8), np.nan, np.float32)
    depth[4, 4] = 1.0
    frame = SubjectFrame(depth, np.ones((8, 8, 3), np.float32), k, 0.0, 0, "test")
    assert not NormalsStage()(frame).valid.any()


def _one_light(direction, power=1.0):
    d = np.asarray(direction, float)[None] / np.linalg.norm(direction)
    return LightSet(d, np.full((1, 3), power), np.ones(1))


def test_phong_matches_a_hand_computed_pixel():
    """One pixel, one light, every term of eq. 4 computed by hand."""
    k = Intrinsics(100.0, 100.0, 2.0, 2.0, 4, 4)
    depth = np.full((4, 4), 2.0, np.float32)
    texture = np.full((4, 4, 3), 0.5, np.float32)
    frame = SubjectFrame(depth, texture, k, 0.0, 0, "test")
    normals = NormalsStage()(frame)
    material = Material(ka=0.0, kd=0.3, ks=0.7, shininess=8.0, attenuation_k=2.0)
    light_dir = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
    relit = RelightStage(material)(frame, normals, _one_light(light_dir, power=4.0))
    row, col = 1, 2
    n = np.array([0.0, 0.0, 1.0])
    p = normals.points_m[row, col].astype(float)
    v = -p / np.linalg.norm(p)
    r = 2 * (n @ light_dir) * n - light_dir
    expected = 0.5 * 4.0 * (0.3 * (n @ light_dir) + 0.7 * max(r @ v, 0) ** 8) / 2.0
    np.testing.assert_allclose(relit.linear_rgb[row, col], expected, rtol=1e-5)


def test_lights_behind_the_surface_and_ambient():
    k = Intrinsics(100.0, 100.0, 2.0, 2.0, 4, 4)
    frame = SubjectFrame(np.full((4, 4), 1.0, np.float32), np.ones((4, 4, 3), np.float32), k, 0.0, 0, "t")
    normals = NormalsStage()(frame)
    behind = LightSet(np.array([[0.0, 0.0, -1.0]]), np.ones((1, 3)), np.ones(1), ambient_rgb=np.full(3, 0.1))
    relit = RelightStage(Material(ka=2.0))(frame, normals, behind)
    np.testing.assert_allclose(relit.linear_rgb, 2.0 * np.pi * 0.1, rtol=1e-6)


def test_relight_refuses_a_bad_rotation():
    with pytest.raises(StationError, match="rotation"):
        RelightStage(rotation=np.ones((3, 3)))
    with pytest.raises(StationError, match="attenuation_k=0"):
        Material(attenuation_k=0.0)


def test_tonemap_puts_the_median_at_mid_grey_and_never_emits_nan():
    linear = np.full((4, 4, 3), 7.0, np.float32)
    linear[0, 0] = np.nan
    exposure = auto_exposure(linear)
    assert exposure == pytest.approx(MID_GREY / 7.0)
    codes = tonemap_srgb8(linear, exposure)
    assert codes.dtype == np.uint8 and codes[0, 0].tolist() == [0, 0, 0]
    assert 117 <= codes[1, 1, 0] <= 119


def test_the_tone_curve_table_is_within_one_code_of_the_exact_curve():
    rng = np.random.default_rng(3)
    linear = rng.lognormal(-2.0, 2.0, (256, 256, 3)).astype(np.float32)
    linear[0, :6, 0] = [np.nan, np.inf, -np.inf, -1.0, 0.0, 1e30]
    codes = tonemap_srgb8(linear, 1.7)
    exact = srgb8_exact(linear.astype(np.float64) * np.float32(1.7))
    difference = np.abs(codes.astype(int) - exact)
    assert difference.max() <= 1 and difference.mean() < 0.02
    assert codes[0, :6, 0].tolist() == [0, 255, 0, 0, 0, 255]
