"""What the stages hand each other, in data-flow order.

    Bracket ─merge─▶ HdrImage ─unwrap─▶ EnvironmentMap ─lights, specular─▶ Lighting
    SubjectFrame ─normals─▶ NormalMap ─relight (with a Lighting)─▶ RelitFrame ─▶ walls

:class:`Lighting` is the boundary between the two sites: Site A makes it from a bracket,
Site B relights every subject frame with the newest one. The stages hand over float32 arrays
(the float64 references, float64); the lat-long maps follow :mod:`station.core.envmap`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.envmap import sample_latlong
from station.core.errors import StationError
from station.core.lightset import LightSet

__all__ = ["EnvironmentMap", "HdrImage", "Lighting", "NormalMap", "RelitFrame", "SpecularMap"]


@dataclass(frozen=True)
class HdrImage:
    """Linear radiance and its variance (H, W, 3) float32, and per-channel flags of unmeasured values.

    ``saturated``: the radiance is a lower bound. ``dark``: the radiance is the longest frame's
    own reading, under the noise floor, and √variance an upper bound (:mod:`station.hdr.merge`).
    ``ghosted`` (H, W) bool: pixels where the merge's deghosting left out some usable frame that
    disagreed with the bracket's newest one (None: deghosting was off).
    """

    radiance: np.ndarray
    saturated: np.ndarray
    dark: np.ndarray
    sequence: int
    variance: np.ndarray | None = None
    ghosted: np.ndarray | None = None


@dataclass(frozen=True)
class EnvironmentMap:
    """Lat-long radiance (H, 2H, 3) float32 in the convention of :mod:`station.core.envmap`."""

    radiance: np.ndarray
    valid: np.ndarray
    solid_angle_sr: np.ndarray
    sequence: int

    def __post_init__(self) -> None:
        """Every environment the lights and specular stages take passes here: a radiance that
        is NaN, inf or negative (which gave "energy error 1.6e292" and exit 0) is refused, as
        is a map whose shape is not (H, 2H, 3) with a mask and solid angles of (H, 2H)."""
        shape = self.radiance.shape
        if len(shape) != 3 or shape[2] != 3 or shape[1] != 2 * shape[0] or shape[0] < 2:
            raise StationError(f"an environment map must be an RGB lat-long map (H, 2H, 3), not {shape}")
        if self.valid.shape != shape[:2] or self.solid_angle_sr.shape != shape[:2]:
            raise StationError("an environment map's mask and solid angles must match its size")
        if not np.isfinite(self.radiance).all():
            raise StationError("the environment map holds NaN or inf radiance")
        if (self.radiance < 0).any():
            raise StationError(
                f"the environment map holds negative radiance (down to {float(self.radiance.min()):.4g}); "
                "radiance cannot be negative"
            )


@dataclass(frozen=True)
class SpecularMap:
    """S_n, the environment convolved with the normalised Phong lobe of exponent n
    (:mod:`station.lighting.specular`), as a lat-long radiance map (h, 2h, 3) float32."""

    radiance: np.ndarray
    shininess: float
    sequence: int = 0

    def lobe_integral(self, reflections: np.ndarray) -> np.ndarray:
        """∫ L(ω) max(0, ω·r)^n dΩ at unit reflection vectors (…, 3): eq. 4's specular sum."""
        return sample_latlong(self.radiance, reflections) * (2.0 * np.pi / (self.shininess + 1.0))


@dataclass(frozen=True)
class Lighting:
    """One bracket's products: the HDR probe, the environment map, the lights and, on the
    prefiltered specular path, the specular map; ``reused`` when the last ones were kept.

    ``hdr`` is None at Site B: the probe stays at Site A (:mod:`station.core.lighting_message`).
    ``captured_s`` is the epoch time the bracket was captured (None where unknown), so a frame
    shaded with this lighting can say how old its light is.
    """

    hdr: HdrImage | None
    env: EnvironmentMap
    lights: LightSet
    specular: SpecularMap | None = None
    reused: bool = False
    captured_s: float | None = None


@dataclass(frozen=True)
class NormalMap:
    """Unit normals (H, W, 3) float32 in the subject camera's frame (NaN where invalid), the
    mask of valid ones, and the camera-frame points (H, W, 3) they were computed from."""

    normals: np.ndarray
    valid: np.ndarray
    points_m: np.ndarray
    sequence: int


@dataclass(frozen=True)
class RelitFrame:
    """Linear relit radiance (H, W, 3) float32, 0 outside ``mask``."""

    linear_rgb: np.ndarray
    mask: np.ndarray
    sequence: int
    timestamp_s: float
