"""Properties that must hold for any input, checked by hypothesis on merge, unwrap, sampling
and the relight kernel: outputs finite and bounded, energy conserved, radiance scaling the
output, and a rotated environment rotating the lights."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from station.core.calibration import InverseResponse, NoiseModel
from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.frames import Bracket, Frame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import HdrImage
from station.drivers.environments import load_environment
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.hdr.merge import merge_reference
from station.lighting.sampling import SAMPLERS
from station.probe.unwrap import EnvmapSettings, UnwrapStage
from station.subject.normals import NormalsSettings, NormalsStage
from station.subject.relight import RelightSettings, RelightStage

FEW = settings(max_examples=15, deadline=None)
SKY = load_environment("sky", 32, sun=0.0).astype(np.float32)
SOLID = latlong_solid_angles(64, 32)
CAMERA = FakeMirrorBallCamera(width=48, height=48, env_height=32, supersample=1, noise=False)
SUBJECT = FakeSubject(width=32, height=32, motion=False).read()
NORMALS = NormalsStage(NormalsSettings("four", backend="numpy"))(SUBJECT)


def _sky_with_sun(row: int, column: int, ratio: float) -> np.ndarray:
    env = SKY.copy()
    env[row, column] = ratio * np.median(SKY)
    return env


def _bracket(radiance: np.ndarray, times: list[float]) -> Bracket:
    frames = [
        Frame(
            np.clip(np.rint(radiance * t * 1023), 0, 1023).astype(np.uint16), 10, t, 1.0, 0.0, i, "synthetic"
        )
        for i, t in enumerate(times)
    ]
    return Bracket.of(frames)


@FEW
@given(
    scale_stops=st.integers(-6, 6),
    seed=st.integers(0, 2**16),
)
def test_merge_is_finite_nonnegative_and_scales_with_radiance(scale_stops, seed):
    """Radiance × 2^k with every exposure ÷ 2^k gives the same codes, so the merge × 2^k."""
    radiance = np.random.default_rng(seed).lognormal(0.0, 2.0, (8, 8, 3))
    times = [1e-3, 8e-3, 64e-3]
    response = InverseResponse.linear(10)
    base = merge_reference(_bracket(radiance, times), response, NoiseModel()).radiance
    scale = 2.0**scale_stops
    scaled = merge_reference(
        _bracket(radiance * scale, [t / scale for t in times]), response, NoiseModel()
    ).radiance
    assert np.all(np.isfinite(base)) and np.all(base >= 0)
    np.testing.assert_allclose(scaled, base * scale, rtol=1e-6)


@FEW
@given(scale=st.floats(1e-6, 1e6))
def test_unwrap_is_finite_bounded_by_its_input_and_linear(scale):
    calibration = CAMERA.factory_calibration()
    stage = UnwrapStage(calibration.ball, calibration.intrinsics, EnvmapSettings(64, 32))
    radiance = (CAMERA.truth.radiance * scale).astype(np.float32)
    flags = np.zeros(radiance.shape, bool)
    env = stage(HdrImage(radiance, flags, flags, 0)).radiance
    ball = radiance[CAMERA.truth.ball_mask]
    assert np.all(np.isfinite(env)) and env.min() >= 0 and env.max() <= ball.max() * (1 + 1e-5)
    unit = stage(HdrImage(CAMERA.truth.radiance.astype(np.float32), flags, flags, 0)).radiance
    np.testing.assert_allclose(env, unit * np.float32(scale), rtol=1e-4, atol=1e-30)


@FEW
@given(
    sampler=st.sampled_from(sorted(SAMPLERS)),
    count=st.integers(1, 64),
    row=st.integers(0, 31),
    column=st.integers(0, 63),
    ratio=st.floats(1.0, 1e6),
)
def test_sampling_conserves_power_and_keeps_the_first_moment(sampler, count, row, column, ratio):
    """Σ lights = ∫ L dΩ, and every light stands at its region's power centroid, so the
    power-weighted sum of directions keeps the map's first moment ∫ L ω dΩ (to the length
    that normalising each region's centroid removes)."""
    env = _sky_with_sun(row, column, ratio)
    directions, power, _ = SAMPLERS.call(sampler, env, SOLID, count)
    texel_power = env.astype(np.float64) * SOLID[..., None]
    np.testing.assert_allclose(power.sum(axis=0), texel_power.sum(axis=(0, 1)), rtol=1e-5)
    assert np.all(np.isfinite(directions)) and np.all(power >= 0)
    luminous = texel_power[..., 1]
    moment = (luminous[..., None] * latlong_directions(64, 32)).sum(axis=(0, 1))
    ours = (power[:, 1:2] * directions).sum(axis=0)
    cosine = ours @ moment / (np.linalg.norm(ours) * np.linalg.norm(moment))
    assert cosine > 0.99


@FEW
@given(sampler=st.sampled_from(["latlong", "median-cut"]), turns=st.integers(1, 7))
def test_rotating_the_environment_about_the_vertical_rotates_the_lights(sampler, turns):
    """A map rolled by an eighth of its width per turn is the world turned by 45° about +y.
    The sun's light turns with it for every sampler; the lat-long grid (8 columns of 8
    texels at 32 lights) turns as a whole: the same powers, each direction turned."""
    env = _sky_with_sun(10, 5, 1e4)
    angle = 2 * np.pi * turns / 8
    rolled = np.roll(env, 8 * turns, axis=1)
    a_dirs, a_power, _ = SAMPLERS.call(sampler, env, SOLID, 32)
    b_dirs, b_power, _ = SAMPLERS.call(sampler, rolled, SOLID, 32)
    # Texel x grows with azimuth φ, d = (cos θ sin φ, sin θ, −cos θ cos φ): φ + α turns d so.
    c, s = np.cos(angle), np.sin(angle)
    expected = a_dirs @ np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]]).T
    brightest_a, brightest_b = np.argmax(a_power[:, 1]), np.argmax(b_power[:, 1])
    assert expected[brightest_a] @ b_dirs[brightest_b] > np.cos(np.radians(1.0))
    if sampler == "latlong":
        match = np.argmax(expected @ b_dirs.T, axis=1)  # each turned light's counterpart
        np.testing.assert_allclose(np.sum(expected * b_dirs[match], axis=1), 1.0, atol=1e-9)
        np.testing.assert_allclose(b_power[match], a_power, rtol=1e-4)


@FEW
@given(
    count=st.integers(0, 40),
    seed=st.integers(0, 2**16),
    scale=st.floats(1e-6, 1e6),
    shininess=st.sampled_from([0.0, 1.0, 20.0, 1e4]),
)
def test_relight_kernel_is_finite_nonnegative_and_linear_in_the_lights(count, seed, scale, shininess):
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(count, 3))
    directions /= np.maximum(np.linalg.norm(directions, axis=1, keepdims=True), 1e-12)
    power = rng.lognormal(0.0, 2.0, (count, 3))
    lights = LightSet(directions, power, np.full(count, 4 * np.pi / max(count, 1)))
    brighter = LightSet(directions, power * scale, lights.solid_angle_sr)
    stage = RelightStage(Material(ks=0.3, shininess=shininess), RelightSettings(backend="opencl"))
    base = stage(SUBJECT, NORMALS, lights).linear_rgb
    scaled = stage(SUBJECT, NORMALS, brighter).linear_rgb
    assert np.all(np.isfinite(base)) and base.min() >= 0
    np.testing.assert_allclose(scaled, base * np.float32(scale), rtol=2e-5, atol=1e-30)
