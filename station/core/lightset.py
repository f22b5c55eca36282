"""The light-set format: distant point lights plus ambient, the output of light sampling.

A light is a unit direction (world frame), an RGB power ∫ L dΩ over its region and the
region's solid angle. Irradiance from a light set is E(n) = Σ power · max(0, n·d), plus
π · ambient. A set may also carry the map's SH9 coefficients and its irradiance map (the
diffuse paths that read the whole map rather than the lights). A set is saved as JSON with
a ``format`` name and ``version``.

Every set is checked where it is made or loaded: directions (N, 3) of unit length (within
:data:`UNIT_TOLERANCE`, then made exactly unit), powers (N, 3) and ambient (3,) finite and not
negative, solid angles (N,) finite and not negative, all of one length N. N = 0 is a valid
set, ambient only (a material that culls every light makes one). A file holding more than
:data:`MAX_LIGHTS` lights is refused before its arrays are built, unless the caller allows more.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from station.core.errors import StationError
from station.core.formats import load_versioned, save_versioned

__all__ = ["FORMAT", "MAX_LIGHTS", "UNIT_TOLERANCE", "VERSION", "LightSet", "irradiance"]

FORMAT = "station-lights"
VERSION = 1

MAX_LIGHTS = 100_000
"""The most lights a sampler makes and a light-set file may hold (``station relight
--max-lights`` allows more): eq. 4 costs pixels × lights. 10⁵ point lights relit 79,518 pixels
in 2.6 s on OpenCL here (PoCL, 2 cores); a set of 10⁶ took 108 s a frame."""
BYTES_PER_LIGHT = 256
"""The most a light takes in a light set's JSON (its direction, power and solid angle, ~150
bytes as written): with :data:`FIXED_BYTES` for the maps, a file larger than the lights allowed
can take is refused by its size before it is parsed (3·10⁶ lights took 1.6 GB to parse)."""
FIXED_BYTES = 8 * 2**20
"""Room in a light set's JSON for what does not grow with the lights (SH9, the irradiance map)."""
UNIT_TOLERANCE = 1e-3
"""How far a light's direction may be from unit length and still be taken as a direction (it
is then normalised: JSON written by hand or from float32 rounds); farther, or zero, is refused,
since its length would silently scale the light."""


@dataclass(frozen=True)
class LightSet:
    """Distant point lights plus an ambient radiance, all in the probe's world frame."""

    directions: np.ndarray
    power_rgb: np.ndarray
    solid_angle_sr: np.ndarray
    ambient_rgb: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sequence: int = 0
    sampled: int = 0
    """How many lights the sampler made before culling (0: not culled)."""
    sh9: np.ndarray | None = None
    """The map's nine SH coefficients (9, 3) for the SH9 diffuse path, when asked for."""
    irradiance: np.ndarray | None = None
    """The map's irradiance E(ω) as a lat-long map (h, 2h, 3) float32, for the irradiance
    diffuse path (:mod:`station.lighting.irradiance`), when asked for."""

    def __post_init__(self) -> None:
        directions = _rows(self.directions, "directions")
        count = len(directions)
        power = _rows(self.power_rgb, "powers")
        solid = np.asarray(self.solid_angle_sr, dtype=np.float64).reshape(-1)
        ambient = np.asarray(self.ambient_rgb, dtype=np.float64)
        if not len(power) == len(solid) == count:
            raise StationError(
                f"a light set needs one power and one solid angle per direction, not {count} "
                f"directions, {len(power)} powers and {len(solid)} solid angles"
            )
        if ambient.shape != (3,):
            raise StationError(f"a light set's ambient radiance is r,g,b, not of shape {ambient.shape}")
        for name, values in (("powers", power), ("solid angles", solid), ("ambient radiance", ambient)):
            if not (np.isfinite(values).all() and (values >= 0).all()):
                raise StationError(f"a light set's {name} must be finite and not negative")
        lengths = np.linalg.norm(directions, axis=1)
        if not (np.abs(lengths - 1.0) <= UNIT_TOLERANCE).all():  # NaN fails too
            raise StationError(
                f"a light set's directions must be unit vectors (within {UNIT_TOLERANCE:g}): "
                "a zero or longer one would scale its light"
            )
        if (np.abs(lengths - 1.0) > 1e-12).any():
            directions = directions / lengths[:, None]
        if self.sh9 is not None and not (self.sh9.shape == (9, 3) and np.isfinite(self.sh9).all()):
            raise StationError("a light set's SH9 coefficients must be 9×3 finite numbers")
        if self.irradiance is not None and not _is_latlong(self.irradiance):
            raise StationError("a light set's irradiance map must be a finite, non-negative 2:1 RGB map")
        for name, value in (
            ("directions", directions),
            ("power_rgb", power),
            ("solid_angle_sr", solid),
            ("ambient_rgb", ambient),
        ):
            object.__setattr__(self, name, value)

    @property
    def count(self) -> int:
        return len(self.directions)

    @property
    def sampled_count(self) -> int:
        """Lights the sampler made, before culling kept :attr:`count` of them."""
        return self.sampled or self.count

    def save(self, path: str | Path) -> None:
        data = {
            "directions": self.directions.tolist(),
            "power_rgb": self.power_rgb.tolist(),
            "solid_angle_sr": self.solid_angle_sr.tolist(),
            "ambient_rgb": list(map(float, self.ambient_rgb)),
            "sampled": self.sampled,
        }
        if self.sh9 is not None:
            data["sh9"] = self.sh9.tolist()
        if self.irradiance is not None:
            data["irradiance"] = self.irradiance.tolist()
        save_versioned(path, FORMAT, VERSION, data)

    @classmethod
    def load(cls, path: str | Path, max_lights: int = MAX_LIGHTS) -> LightSet:
        """The light set in ``path``, refused in one sentence naming the file when it is not
        valid or holds more than ``max_lights`` lights (counted before any array is built)."""
        size = Path(path).stat().st_size if Path(path).is_file() else 0
        if size > max_lights * BYTES_PER_LIGHT + FIXED_BYTES:
            raise StationError(
                f"light set {path} is {size / 1e6:.0f} MB, more than {max_lights} lights can take "
                "(station relight --max-lights allows more; each light costs time in every frame)"
            )
        data = load_versioned(path, FORMAT, VERSION, "light set")
        count = len(data["directions"]) if isinstance(data.get("directions"), list) else 0
        if count > max_lights:
            raise StationError(
                f"light set {path} holds {count} lights, more than the {max_lights} allowed "
                "(station relight --max-lights allows more; each light costs time in every frame)"
            )
        try:
            sh9 = np.asarray(data["sh9"], float) if "sh9" in data else None
            irr = np.asarray(data["irradiance"], np.float32) if "irradiance" in data else None
            return cls(
                np.asarray(data["directions"], float),
                np.asarray(data["power_rgb"], float),
                np.asarray(data["solid_angle_sr"], float),
                np.asarray(data["ambient_rgb"], float),
                sampled=int(data.get("sampled", 0)),
                sh9=sh9,
                irradiance=irr,
            )
        except (KeyError, TypeError, ValueError, AttributeError):
            raise StationError(f"light set {path} is not valid") from None
        except StationError as exc:  # a value that cannot be: say which file holds it
            raise StationError(f"light set {path}: {exc}") from None


def _rows(values: np.ndarray, name: str) -> np.ndarray:
    """``values`` as float64 rows of three ((0, 3) for an empty list, as JSON gives it)."""
    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        return array.reshape(0, 3)
    if array.ndim != 2 or array.shape[1] != 3:
        raise StationError(f"a light set's {name} must be rows of three, not of shape {array.shape}")
    return array


def _is_latlong(image: np.ndarray) -> bool:
    """Whether an array is a finite, non-negative RGB lat-long map (h ≥ 2, 2h, 3)."""
    shape = image.shape
    return (
        len(shape) == 3
        and shape[0] >= 2
        and shape[1:] == (2 * shape[0], 3)
        and bool(np.isfinite(image).all())
        and bool((image >= 0).all())
    )


def irradiance(lights: LightSet, normals: np.ndarray) -> np.ndarray:
    """Irradiance E(n) (…, 3) at unit normals (…, 3) in the lights' frame."""
    cosines = np.maximum(normals @ lights.directions.T, 0.0)
    return cosines @ lights.power_rgb + np.pi * lights.ambient_rgb
