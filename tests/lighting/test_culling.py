"""Culling lights by material: energy kept in the ambient term, and what it costs."""

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.lightset import LightSet, irradiance
from station.core.material import Material
from station.drivers.environments import load_environment
from station.lighting.culling import cull_lights
from station.lighting.sampling import latlong_grid
from station.report.accuracy import exact_irradiance, nrmse, unit_vectors

SOLID = latlong_solid_angles(360, 180)
NORMALS = unit_vectors(2000)
SKY = load_environment("sky", 180, sun=1e5)
LIGHTS = LightSet(*latlong_grid(SKY, SOLID, 128))
MATTE, GLOSSY = Material(ks=0.0), Material(ks=0.5, shininess=200)


def test_dropped_power_goes_to_the_ambient_term():
    culled = cull_lights(LIGHTS, MATTE)
    assert 0 < culled.count < LIGHTS.count and culled.sampled == LIGHTS.count
    total = culled.power_rgb.sum(axis=0) + 4 * np.pi * culled.ambient_rgb
    np.testing.assert_allclose(total, LIGHTS.power_rgb.sum(axis=0), rtol=1e-12)
    # The mean irradiance over all normals (Σ P / 4 + π · ambient) is unchanged.
    np.testing.assert_allclose(
        irradiance(culled, NORMALS).mean(axis=0), irradiance(LIGHTS, NORMALS).mean(axis=0), rtol=0.03
    )


@pytest.mark.parametrize("threshold, kept, limit", [(0.003, 0.5, 0.006), (0.01, 0.3, 0.03)])
def test_the_error_culling_costs_against_the_exact_irradiance(threshold, kept, limit):
    """Measured: 77 of 128 lights at 0.39% for the default 0.3%, 48 at 2.5% for 1% (0.22% unculled)."""
    culled = cull_lights(LIGHTS, MATTE, threshold)
    assert kept * LIGHTS.count < culled.count < LIGHTS.count
    assert nrmse(irradiance(culled, NORMALS), exact_irradiance(SKY, NORMALS)) < limit


def test_a_sharp_highlight_keeps_more_lights_than_a_matte_surface():
    matte = cull_lights(LIGHTS, MATTE, 0.01, point_specular=True)
    glossy = cull_lights(LIGHTS, GLOSSY, 0.01, point_specular=True)
    assert glossy.count > matte.count
    # With the specular from the prefiltered map, the lights carry only k_d.
    assert (
        cull_lights(LIGHTS, GLOSSY, 0.01).count == cull_lights(LIGHTS, Material(ks=0.0, kd=0.5), 0.01).count
    )


def test_a_material_without_diffuse_needs_no_lights_on_the_prefiltered_path():
    culled = cull_lights(LIGHTS, Material(kd=0.0, ks=1.0), 0.01)
    assert culled.count == 0
    np.testing.assert_allclose(4 * np.pi * culled.ambient_rgb, LIGHTS.power_rgb.sum(axis=0), rtol=1e-12)


def test_threshold_zero_keeps_everything_and_a_bad_threshold_is_refused():
    assert cull_lights(LIGHTS, MATTE, 0.0) is LIGHTS
    with pytest.raises(StationError, match="cull threshold"):
        cull_lights(LIGHTS, MATTE, 1.5)
