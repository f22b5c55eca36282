"""The pipeline: settings wire the stages, lighting is reused while the probe stays the same,
and the whole chain from a bracket and a depth frame reaches a finite relit frame."""

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.material import Material
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.hdr.merge import MergeSettings
from station.lighting.irradiance import IRRADIANCE_ROWS
from station.lighting.lights import LightsSettings
from station.loop.pipeline import Pipeline
from station.loop.settings import KernelSettings, RunSettings, Settings
from station.probe.unwrap import EnvmapSettings
from station.subject.normals import NormalsSettings
from station.subject.relight import RelightSettings

EXPOSURES = (1 / 120000, 1 / 7500, 1 / 480, 1 / 30)
PROBE = {"width": 200, "height": 200, "env_height": 128, "supersample": 2, "latency": 0}


def test_an_unchanged_probe_reuses_lights_and_specular_map_and_a_changed_one_does_not():
    camera = FakeMirrorBallCamera(**PROBE)
    pipeline = Pipeline(camera.factory_calibration(), Settings(merge=MergeSettings(backend="numpy")))
    first = pipeline.light(camera.capture_bracket(EXPOSURES))
    again = pipeline.light(camera.capture_bracket(EXPOSURES))  # new noise, same scene
    assert not first.reused and again.reused
    assert again.lights is first.lights and again.specular is first.specular and again.hdr is not first.hdr
    brighter = FakeMirrorBallCamera(**PROBE, sun=2e4)
    changed = pipeline.light(brighter.capture_bracket(EXPOSURES))
    assert not changed.reused and changed.lights is not first.lights
    # The sun clips even the shortest exposure, so its doubling shows only in part.
    assert changed.lights.power_rgb.sum() > 1.05 * first.lights.power_rgb.sum()


def test_reuse_threshold_zero_always_recomputes():
    camera = FakeMirrorBallCamera(**PROBE)
    pipeline = Pipeline(
        camera.factory_calibration(),
        Settings(merge=MergeSettings(backend="numpy"), lights=LightsSettings(reuse_threshold=0.0)),
    )
    bracket = camera.capture_bracket(EXPOSURES)
    assert not pipeline.light(bracket).reused and not pipeline.light(bracket).reused


SMALL = {"width": 96, "height": 96, "env_height": 64, "supersample": 1, "latency": 0}


def test_each_section_of_the_settings_reaches_its_stage():
    settings = Settings(
        merge=MergeSettings(weighting="hat", backend="numpy"),
        envmap=EnvmapSettings(64, 32, supersample=1),
        lights=LightsSettings(method="latlong", count=18, cull_threshold=0.0),
        normals=NormalsSettings(method="eight", edge_threshold=0.1, backend="numpy"),
        relight=RelightSettings(backend="numpy", view="orthographic", diffuse="sh9", specular="lights"),
        material=Material(ks=0.2, shininess=8.0),
        kernels=KernelSettings(device="no such device"),
    )
    pipeline = Pipeline(FakeMirrorBallCamera(**SMALL).factory_calibration(), settings)
    site_a = pipeline.lighting
    assert site_a is not None and site_a.times is pipeline.times
    assert site_a.merge.settings is settings.merge
    assert site_a.unwrap.valid.shape == (32, 64) and site_a.unwrap.k == 1
    assert site_a.sample_lights.settings is settings.lights
    assert site_a.sample_lights.sh9 and site_a.sample_lights.point_specular  # SH9 diffuse, point specular
    assert site_a.prefilter is None  # the specular comes from the lights: no map to build
    assert not site_a.sample_lights.irradiance  # nor an irradiance map: SH9 gives the diffuse
    assert pipeline.normals.settings is settings.normals and pipeline.relight.settings is settings.relight
    assert pipeline.normals.device == pipeline.relight.device == site_a.merge.device == "no such device"


def test_a_site_b_pipeline_has_no_lighting_stages_and_says_so():
    """Without a calibration (Site B: the lighting comes from Site A) only the shading is built."""
    pipeline = Pipeline(None, Settings(kernels=KernelSettings(device="no such device")))
    assert pipeline.lighting is None and set(pipeline.build_s) == {"stages"}
    bracket = FakeMirrorBallCamera(**SMALL).capture_bracket()
    with pytest.raises(StationError, match="comes from Site A"):
        pipeline.light(bracket)


def test_the_whole_chain_gives_a_finite_frame_on_numpy_without_touching_a_device():
    """Every stage on its numpy reference: the device named in the settings is never opened."""
    settings = Settings(
        merge=MergeSettings(backend="numpy"),
        envmap=EnvmapSettings(64, 32, supersample=1),
        lights=LightsSettings(count=16),
        normals=NormalsSettings(backend="numpy"),
        relight=RelightSettings(backend="numpy"),
        kernels=KernelSettings(device="no such device"),
    )
    camera = FakeMirrorBallCamera(**SMALL)
    pipeline = Pipeline(camera.factory_calibration(), settings)
    lighting = pipeline.light(camera.capture_bracket())
    assert lighting.specular is not None and lighting.lights.count <= 16
    # The default diffuse path: an irradiance map per lighting update, carried by the lights.
    assert settings.relight.diffuse == "irradiance" and lighting.lights.irradiance is not None
    assert lighting.lights.irradiance.shape == (IRRADIANCE_ROWS, 2 * IRRADIANCE_ROWS, 3)
    frame = FakeSubject(width=64, height=64, motion=False).read()
    normals, relit = pipeline.shade(frame, lighting)
    assert np.array_equal(relit.mask, normals.valid) and relit.mask.any()
    assert np.all(np.isfinite(relit.linear_rgb)) and relit.linear_rgb[relit.mask].max() > 0
    assert {"merge", "unwrap", "lights", "specular", "normals", "relight"} <= set(
        pipeline.times.first_ms
    )  # each run once


def test_a_calibration_without_the_ball_is_refused():
    calibration = FakeMirrorBallCamera(**SMALL).factory_calibration()
    bare = type(calibration)(calibration.response)
    with pytest.raises(StationError, match="no mirror-ball geometry"):
        Pipeline(bare)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: LightsSettings(method="random"), "unknown light sampler 'random'"),
        (lambda: LightsSettings(reuse_threshold=-1.0), "reuse threshold -1.0"),
        (lambda: EnvmapSettings(100, 40), "must be 2:1"),
        (lambda: RelightSettings(specular="points"), "unknown specular path 'points'"),
        (lambda: MergeSettings(backend="cuda"), "unknown merge backend 'cuda'"),
        (lambda: NormalsSettings(edge_threshold=2.0), "edge threshold 2.0"),
        (lambda: RunSettings(reconnect_first_s=0.0), "reconnect_first_s = 0.0 must be a finite, positive"),
    ],
)
def test_settings_refuse_what_no_stage_can_do(make, message):
    with pytest.raises(StationError, match=message):
        make()
