"""The relighting's second paths (prefiltered specular, SH9 diffuse) and temporal reuse of lighting."""

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.material import Material
from station.drivers.environments import load_environment
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.merge import MergeSettings
from station.lighting.lights import LightsSettings
from station.lighting.sampling import variance_min
from station.lighting.sh9 import sh9_coefficients
from station.lighting.specular import PhongPrefilter
from station.loop.pipeline import Pipeline
from station.loop.settings import Settings
from station.report.accuracy import exact_irradiance, exact_lobe, nrmse, unit_vectors
from station.subject.phong import phong

SOLID = latlong_solid_angles(360, 180)
ENV = load_environment("sky", 180)
LIGHTS = LightSet(*variance_min(ENV, SOLID, 128), sh9=sh9_coefficients(ENV, SOLID))
# A quarter turn about +Y from the probe's frame to the subject camera's.
ROTATION = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def _facing_normals(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals towards a camera on +Z, and the view vectors (+Z)."""
    normals = unit_vectors(count, seed=3)
    normals[:, 2] = np.abs(normals[:, 2])
    return normals, np.tile([0.0, 0.0, 1.0], (count, 1))


def test_prefiltered_specular_is_the_lobe_along_the_reflected_view():
    normals, view = _facing_normals(1000)
    material = Material(ka=0.0, kd=0.0, ks=0.5, shininess=50.0)
    specular = PhongPrefilter(50)(ENV)
    shaded = phong(normals, view, np.ones_like(normals), LIGHTS, material, ROTATION, specular_map=specular)
    reflected = 2.0 * np.sum(normals * view, axis=1, keepdims=True) * normals - view
    reference = 0.5 * exact_lobe(ENV, reflected @ ROTATION, 50)  # back into the probe's frame
    assert nrmse(shaded, reference) < 0.025


def test_sh9_diffuse_path_against_the_exact_irradiance():
    normals, view = _facing_normals(1000)
    smooth = load_environment("sky", 180, sun=0.0)
    lights = LightSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), sh9=sh9_coefficients(smooth, SOLID))
    material = Material(ka=0.0, kd=1.0, ks=0.0)
    shaded = phong(normals, view, np.ones_like(normals), lights, material, ROTATION, diffuse="sh9")
    assert nrmse(shaded, exact_irradiance(smooth, normals @ ROTATION)) < 0.05
    with pytest.raises(StationError, match="SH9 coefficients"):
        phong(
            normals,
            view,
            np.ones_like(normals),
            LightSet(*variance_min(ENV, SOLID, 8)),
            material,
            ROTATION,
            diffuse="sh9",
        )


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
        camera.factory_calibration(), Settings(merge=MergeSettings(backend="numpy"), lights=LightsSettings(reuse_threshold=0.0))
    )
    bracket = camera.capture_bracket(EXPOSURES)
    assert not pipeline.light(bracket).reused and not pipeline.light(bracket).reused
