"""The device-resident frame (``kernels/subject_chain.py``) against the host path and the float64
references, on PoCL.

Stated tolerances: the 8-bit frame within one code of the host path's (normals, relight and the
table tone map one after the other), the same pixels relit, the linear frame within 1e-4 of the
host's relative to the peak, normals within 0.1° of the host kernel's, the bilateral filter's
depth within 2e-6 relative of its float64 reference (measured: 1 code in 0.3% of values, 5e-5
of the peak, 0.04°, under 1e-6).
"""

from dataclasses import replace

import numpy as np
import pytest

from station.core.colour import srgb8_exact
from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.imageio import read_image
from station.core.material import Material
from station.core.products import EnvironmentMap, Lighting
from station.core.timing import StageTimes
from station.drivers.environments import load_environment
from station.drivers.fake_subject import FakeSubject
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.specular import PhongPrefilter
from station.subject.device_shading import DeviceShading
from station.subject.normals import NORMAL_METHODS, NormalsSettings, NormalsStage, bilateral_depth_reference
from station.subject.relight import RelightSettings, RelightStage
from station.subject.tonemap import auto_exposure, tonemap_srgb8
from tests.subject.test_depth_noise import KINECT

SIZE = 160
FRAMES = FakeSubject(width=SIZE, height=SIZE, noise=True)
FRAME = FRAMES.read()
MATERIAL = Material()


def _lighting() -> Lighting:
    radiance = load_environment("sky", 90)
    solid = latlong_solid_angles(180, 90)
    env = EnvironmentMap(radiance, np.ones(radiance.shape[:2], bool), solid, 0)
    lights = LightsStage(LightsSettings(count=64), MATERIAL, irradiance=True)(env)
    return Lighting(None, env, lights, PhongPrefilter(MATERIAL.shininess, 180, 90)(radiance))


LIGHTING = _lighting()


def _stages(method: str, specular: str = "prefiltered") -> tuple[NormalsStage, RelightStage]:
    normals = NormalsStage(NormalsSettings(method))
    return normals, RelightStage(MATERIAL, RelightSettings(specular=specular))


def _host(normals: NormalsStage, relight: RelightStage, frame, lighting, exposure=None):
    normal_map = normals(frame)
    specular = lighting.specular if relight.settings.specular == "prefiltered" else None
    relit = relight(frame, normal_map, lighting.lights, specular)
    exposure = auto_exposure(relit.linear_rgb, relit.mask) if exposure is None else exposure
    return normal_map, relit, exposure, tonemap_srgb8(relit.linear_rgb, exposure)


def _lights_only(lighting: Lighting) -> Lighting:
    return replace(lighting, specular=None)


@pytest.mark.parametrize("method", list(NORMAL_METHODS.names))
def test_the_device_frame_matches_the_host_path(method):
    normals, relight = _stages(method)
    device = DeviceShading(normals, relight, StageTimes())
    normal_map, relit, exposure, _ = _host(normals, relight, FRAME, LIGHTING)
    shading = device.submit(FRAME, LIGHTING, None, linear=True)
    shaded = shading.result()
    assert shaded.exposure == pytest.approx(exposure, rel=1e-4)
    assert np.array_equal(shaded.mask, relit.mask)
    codes = np.abs(shaded.srgb8.astype(int) - tonemap_srgb8(relit.linear_rgb, shaded.exposure))
    assert codes.max() <= 1 and np.mean(codes > 0) < 0.01
    assert not shaded.srgb8[~relit.mask].any()
    peak = relit.linear_rgb.max()
    assert np.abs(shaded.linear_rgb - relit.linear_rgb).max() <= 1e-4 * peak
    device_normals = shading.normal_map()
    assert np.array_equal(device_normals.valid, normal_map.valid)
    cosine = np.sum(device_normals.normals * normal_map.normals, axis=-1)[relit.mask]
    assert np.degrees(np.arccos(np.clip(cosine.min(), -1, 1))) < 0.1


def test_point_light_specular_with_an_unrolled_power_matches_the_host():
    normals, relight = _stages("four", specular="lights")
    lighting = _lights_only(LIGHTING)
    _, _relit, exposure, srgb8 = _host(normals, relight, FRAME, lighting)
    shaded = DeviceShading(normals, relight, StageTimes()).submit(FRAME, lighting, exposure).result()
    assert np.abs(shaded.srgb8.astype(int) - srgb8).max() <= 1


def test_the_smoothed_depth_matches_its_float64_reference():
    normals, relight = _stages("smoothed")
    shading = DeviceShading(normals, relight, StageTimes()).submit(FRAME, LIGHTING, 1.0)
    shading.result()
    device = shading.normal_map()
    present = FRAME.mask & np.isfinite(FRAME.depth_m)
    reference = bilateral_depth_reference(np.where(present, FRAME.depth_m, np.nan).astype(np.float64))
    depth = -device.points_m[..., 2]
    assert np.array_equal(np.isfinite(depth), np.isfinite(reference))
    assert np.nanmax(np.abs(depth / reference - 1)) < 2e-6


def test_a_subject_that_moves_leaves_no_trail_on_the_wall():
    """The background is filled once: pixels the subject leaves must go back to black."""
    normals, relight = _stages("eight")
    device = DeviceShading(normals, relight, StageTimes())
    device.submit(FRAME, LIGHTING, 1.0).result()
    moved = replace(
        FRAME,
        depth_m=np.roll(FRAME.depth_m, 17, axis=1),
        texture_rgb=np.roll(FRAME.texture_rgb, 17, axis=1),
        mask=np.roll(FRAME.mask, 17, axis=1),
    )
    shaded = device.submit(moved, LIGHTING, 1.0).result()
    _, relit, _, srgb8 = _host(normals, relight, moved, LIGHTING, 1.0)
    assert np.array_equal(shaded.mask, relit.mask)
    assert not shaded.srgb8[~relit.mask].any()
    assert np.abs(shaded.srgb8.astype(int) - srgb8).max() <= 1


def test_two_frames_in_flight_each_come_back_whole():
    normals, relight = _stages("smoothed")
    device = DeviceShading(normals, relight, StageTimes())
    frames = [FRAMES.read() for _ in range(3)]
    first = device.submit(frames[0], LIGHTING, 1.0)
    second = device.submit(frames[1], LIGHTING, 1.0)  # submitted before the first is collected
    results = [first.result(), second.result()]
    for frame, shaded in zip(frames, results, strict=False):
        _, _, _, srgb8 = _host(normals, relight, frame, LIGHTING, 1.0)
        assert np.abs(shaded.srgb8.astype(int) - srgb8).max() <= 1


def test_nan_from_the_relight_never_reaches_the_wall():
    normals, relight = _stages("four")
    texture = FRAME.texture_rgb.copy()
    texture[FRAME.mask] = np.inf
    with pytest.raises(StationError, match="NaN or inf"):
        DeviceShading(normals, relight, StageTimes()).submit(
            replace(FRAME, texture_rgb=texture), LIGHTING, 1.0
        ).result()


def test_no_depth_gives_a_black_frame():
    normals, relight = _stages("smoothed")
    empty = replace(FRAME, depth_m=np.full_like(FRAME.depth_m, np.nan), mask=np.zeros_like(FRAME.mask))
    shaded = DeviceShading(normals, relight, StageTimes()).submit(empty, LIGHTING, 1.0).result()
    assert not shaded.srgb8.any() and not shaded.mask.any()


def test_the_device_tone_map_is_within_one_code_of_the_exact_curve():
    """A ramp over every decade the wall can show, black and white ends, through the chain's
    tone map (the relit value is the albedo, under a white ambient light of 1)."""
    normals, _ = _stages("four")
    values = np.concatenate([[0.0, 1e-9], np.geomspace(1e-7, 4.0, SIZE * SIZE - 2)]).astype(np.float32)
    flat = replace(
        FRAME,
        depth_m=np.full((SIZE, SIZE), 1.5, np.float32),
        mask=np.ones((SIZE, SIZE), bool),
        texture_rgb=np.repeat(values.reshape(SIZE, SIZE, 1), 3, axis=2),
    )
    white = Material(ka=1 / np.pi, kd=0.0, ks=0.0)
    ambient = replace(LIGHTING.lights, ambient_rgb=np.ones(3))
    stage = RelightStage(white, RelightSettings(diffuse="lights", specular="lights"))
    shaded = DeviceShading(normals, stage, StageTimes()).submit(
        flat, replace(LIGHTING, lights=ambient, specular=None), 1.0
    )
    codes = shaded.result().srgb8.astype(int)
    exact = srgb8_exact(flat.texture_rgb.astype(np.float64))
    relit = shaded.result().mask
    assert relit.all()
    assert np.abs(codes - exact).max() <= 1
    assert np.mean(codes != exact) < 0.01


def test_the_device_frame_matches_the_host_path_on_real_kinect_depth(shared_data):
    """A real 640×480 Kinect frame (holes, ringed outline, disparity steps), smoothed as the loop
    does: the same pixels relit and the 8-bit frame within one code of the host path's."""
    path = sorted((shared_data / "person").glob("*_depth.png"))[0]
    metres = read_image(path)[..., 0].astype(np.float32) / 1000.0
    depth = np.where((metres > 0) & (metres < 1.5), metres, np.float32(np.nan))
    texture = np.full((*depth.shape, 3), 0.5, np.float32)
    frame = SubjectFrame(depth, texture, KINECT, 0.0, 0, "person")
    normals, relight = _stages("smoothed")
    _, relit, exposure, srgb8 = _host(normals, relight, frame, LIGHTING)
    shaded = DeviceShading(normals, relight, StageTimes()).submit(frame, LIGHTING, exposure).result()
    assert relit.mask.sum() > 30_000
    assert np.array_equal(shaded.mask, relit.mask)
    codes = np.abs(shaded.srgb8.astype(int) - srgb8)
    assert codes.max() <= 1 and np.mean(codes > 0) < 0.01
