"""The subject's material: the Phong coefficients of the paper's eq. 4."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError

__all__ = ["Material"]


@dataclass(frozen=True)
class Material:
    """Phong coefficients of eq. 4; ``shininess`` is the exponent n."""

    ka: float = 1.0
    """k_a, the ambient coefficient: it scales the light set's ambient term."""
    kd: float = 1.0 / np.pi
    """k_d, the diffuse coefficient; 1/π makes a white surface Lambertian (radiance E/π)."""
    ks: float = 0.05
    """k_s, the specular coefficient; 0 turns the highlight off."""
    shininess: float = 20.0
    """n, the Phong exponent; larger is a smaller, sharper highlight."""
    attenuation_k: float = 1.0
    """k in the attenuation 1/(r + k) of every light but the ambient (the lights are distant: r = 0)."""

    def __post_init__(self) -> None:
        for name in ("ka", "kd", "ks", "shininess", "attenuation_k"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise StationError(f"material {name}={value} must be finite and not negative")
        if self.attenuation_k == 0:
            raise StationError("material attenuation_k=0 divides by zero for distant lights (r = 0)")
