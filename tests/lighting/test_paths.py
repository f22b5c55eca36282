"""The relighting's second paths (prefiltered specular, SH9 diffuse) against the exact integrals."""

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.lightset import LightSet
from station.core.material import Material
from station.drivers.environments import load_environment
from station.lighting.sampling import variance_min
from station.lighting.sh9 import sh9_coefficients
from station.lighting.specular import PhongPrefilter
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
