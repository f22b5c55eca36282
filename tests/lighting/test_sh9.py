"""SH9 irradiance against the exact all-pixel integral (DESIGN.md measured 4.5% nRMSE)."""

import numpy as np

from station.core.envmap import latlong_directions, latlong_solid_angles
from station.drivers.environments import load_environment
from station.lighting.sh9 import sh9_coefficients, sh9_irradiance
from station.report.accuracy import exact_irradiance, nrmse, unit_vectors

SOLID = latlong_solid_angles(360, 180)
NORMALS = unit_vectors(500, seed=1)


def _exact(env: np.ndarray) -> np.ndarray:
    return exact_irradiance(env, NORMALS)


def test_a_constant_sky_is_exact():
    """E = π everywhere, to the 1° grid's quadrature error (~1e-5) for the order-2 terms."""
    env = np.ones((180, 360, 3), np.float32)
    np.testing.assert_allclose(sh9_irradiance(sh9_coefficients(env, SOLID), NORMALS), np.pi, rtol=1e-4)


def test_a_linear_gradient_is_exact():
    """Order-1 content is captured exactly: L = 1 + 0.5 y gives E = π + (π/3) y... to float accuracy."""
    dirs = latlong_directions(360, 180)
    env = np.repeat((1.0 + 0.5 * dirs[..., 1:2]), 3, axis=2)
    np.testing.assert_allclose(sh9_irradiance(sh9_coefficients(env, SOLID), NORMALS), _exact(env), rtol=1e-3)


def test_smooth_skies_are_within_a_few_percent():
    env = load_environment("sky", 180, sun=0.0)
    exact = _exact(env)
    assert nrmse(sh9_irradiance(sh9_coefficients(env, SOLID), NORMALS), exact) < 0.05
