"""The relighting's second paths (prefiltered specular, SH9 and irradiance-map diffuse) against
the exact integrals."""

from dataclasses import replace

import numpy as np
import pytest

from station.core.checkout import SHARED_DATA
from station.core.envmap import latlong_directions, latlong_solid_angles, sample_latlong
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.material import Material
from station.drivers.environments import load_environment
from station.lighting.irradiance import IRRADIANCE_ROWS, IrradiancePrefilter
from station.lighting.sampling import variance_min
from station.lighting.sh9 import sh9_coefficients
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import evaluation_maps, exact_irradiance, exact_lobe, nrmse, unit_vectors
from station.subject.phong import diffuse_path, phong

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


def test_irradiance_map_path_is_within_0_3_percent_on_every_map():
    """The default diffuse path against the exact all-texel integral, on the fakes and (when
    ../shared/data is there) the 8 real probes: ≤ 0.3% each (0.16% measured at worst, sunrise)."""
    normals = unit_vectors(2000)
    prefilter = IrradiancePrefilter()
    errors = {
        name: nrmse(sample_latlong(prefilter(env), normals), exact_irradiance(env, normals))
        for name, env in evaluation_maps(180, SHARED_DATA / "probes").items()
    }
    assert max(errors.values()) <= 0.003, errors


def test_irradiance_map_texels_are_the_all_texel_integral_at_any_map_size():
    """The map's rows are fixed; each texel holds E along its direction, computed from every
    texel of an environment coarser or finer than it: within 0.1% from 45 and 180 rows (a sky
    with its sun), 0.5% from 8 rows (16 columns hold only 9 azimuthal frequencies)."""
    directions = latlong_directions(2 * IRRADIANCE_ROWS, IRRADIANCE_ROWS).reshape(-1, 3)
    for height, limit in ((8, 5e-3), (45, 1e-3), (180, 1e-3)):
        env = load_environment("sky", height) if height > 8 else np.full((8, 16, 3), 0.5, np.float32)
        irradiance = IrradiancePrefilter(2 * height, height)(env)
        assert irradiance.shape == (IRRADIANCE_ROWS, 2 * IRRADIANCE_ROWS, 3)
        reference = exact_irradiance(env, directions)
        assert nrmse(irradiance.reshape(-1, 3), reference) < limit, height


def test_irradiance_diffuse_path_in_phong_and_its_fallback_to_the_lights():
    normals, view = _facing_normals(1000)
    material = Material(ka=0.0, kd=1.0, ks=0.0)
    with_map = replace(LIGHTS, irradiance=IrradiancePrefilter()(ENV))
    shaded = phong(normals, view, np.ones_like(normals), with_map, material, ROTATION, diffuse="irradiance")
    assert nrmse(shaded, exact_irradiance(ENV, normals @ ROTATION)) < 0.003
    assert diffuse_path("irradiance", with_map) == "irradiance"
    assert diffuse_path("irradiance", LIGHTS) == "lights"  # a set without a map: its lights
    np.testing.assert_array_equal(
        phong(normals, view, np.ones_like(normals), LIGHTS, material, ROTATION, diffuse="irradiance"),
        phong(normals, view, np.ones_like(normals), LIGHTS, material, ROTATION, diffuse="lights"),
    )
