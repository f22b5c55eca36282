"""Diffuse irradiance from nine spherical-harmonic coefficients.

R. Ramamoorthi and P. Hanrahan (2001), "An Efficient Representation for Irradiance
Environment Maps": projecting the environment onto the real spherical harmonics up to
order 2 and convolving with the clamped cosine (factors π, 2π/3, π/4 per order) gives
irradiance to within a few percent for any normal, with no lights at all. Projection
sums run in float64 over the map's texels with their exact solid angles.

Public objects: :func:`sh9_coefficients` (map → (9, 3)) and :func:`sh9_irradiance`
(coefficients, normals → irradiance).
"""

from __future__ import annotations

import numpy as np

from station.core.envmap import latlong_directions

__all__ = ["COSINE_LOBE", "sh9_coefficients", "sh9_irradiance"]

COSINE_LOBE = np.array([np.pi] + [2.0 * np.pi / 3.0] * 3 + [np.pi / 4.0] * 5)
"""The clamped cosine's convolution factor for each of the nine basis functions (orders 0, 1, 2)."""


def _basis(d: np.ndarray) -> np.ndarray:
    """The nine real spherical harmonics at unit directions (…, 3) → (…, 9)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    c0, c1 = 0.5 / np.sqrt(np.pi), np.sqrt(3.0 / (4.0 * np.pi))
    c2, c3, c4 = np.sqrt(15.0 / (4.0 * np.pi)), np.sqrt(5.0 / (16.0 * np.pi)), np.sqrt(15.0 / (16.0 * np.pi))
    return np.stack(
        [
            np.full_like(x, c0),
            c1 * y,
            c1 * z,
            c1 * x,
            c2 * x * y,
            c2 * y * z,
            c3 * (3.0 * z * z - 1.0),
            c2 * x * z,
            c4 * (x * x - y * y),
        ],
        axis=-1,
    )


def sh9_coefficients(radiance: np.ndarray, solid_angle_sr: np.ndarray) -> np.ndarray:
    """Projections L_lm of a lat-long map (H, 2H, 3) onto the nine basis functions: (9, 3), float64."""
    height, width = solid_angle_sr.shape
    basis = _basis(latlong_directions(width, height)).reshape(-1, 9)
    weighted = radiance.astype(np.float64).reshape(-1, 3) * solid_angle_sr.reshape(-1, 1)
    return basis.T @ weighted


def sh9_irradiance(coefficients: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Irradiance (…, 3) at unit normals (…, 3) from :func:`sh9_coefficients`."""
    return _basis(normals) @ (coefficients * COSINE_LOBE[:, None])
