"""SH9 irradiance against the exact all-pixel integral (DESIGN.md measured 4.5% nRMSE)."""

import numpy as np

from drivers.environments import load_environment
from station.envmap import latlong_directions, latlong_solid_angles
from station.lightset import LightSet, irradiance
from station.sh9 import sh9_coefficients, sh9_irradiance

SOLID = latlong_solid_angles(360, 180)
NORMALS = np.random.default_rng(1).normal(size=(500, 3))
NORMALS /= np.linalg.norm(NORMALS, axis=1, keepdims=True)


def _exact(env: np.ndarray) -> np.ndarray:
    every = LightSet(
        latlong_directions(360, 180).reshape(-1, 3),
        (env.astype(np.float64) * SOLID[..., None]).reshape(-1, 3),
        SOLID.reshape(-1),
    )
    return np.concatenate([irradiance(every, chunk) for chunk in np.array_split(NORMALS, 5)])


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
    error = np.sqrt(np.mean((sh9_irradiance(sh9_coefficients(env, SOLID), NORMALS) - exact) ** 2))
    assert error / np.sqrt(np.mean(exact**2)) < 0.05
