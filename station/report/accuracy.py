"""High-accuracy references and error measures that tests, benchmarks and reports share.

The references are the exact all-pixel float64 integrals over a lat-long map (every texel
a light of its own power): irradiance E(n) = Σ L Ω max(0, n·d) and the Phong lobe
Σ L Ω max(0, r·d)^n. Errors are nRMSE: the RMS difference over the RMS of the reference.
The evaluation maps are the procedural ``sky`` (sun 1e4×) and ``panels``, plus the real
probes of ``../shared/data/probes`` when present, all area-averaged to one size.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from station.core.checkout import SHARED_DATA
from station.core.envmap import latlong_directions, latlong_solid_angles
from station.drivers.environments import load_environment

__all__ = [
    "PROBES",
    "CropBox",
    "angle_deg",
    "crop_boxes",
    "evaluation_maps",
    "exact_irradiance",
    "exact_lobe",
    "nrmse",
    "subject_interior",
    "sun_error_deg",
    "unit_vectors",
]

PROBES = SHARED_DATA / "probes"


def nrmse(estimate: np.ndarray, reference: np.ndarray) -> float:
    return float(np.sqrt(np.mean((estimate - reference) ** 2)) / np.sqrt(np.mean(reference**2)))


def unit_vectors(count: int, seed: int = 0) -> np.ndarray:
    """``count`` directions uniform on the sphere, (count, 3), reproducible by seed."""
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def evaluation_maps(height: int = 180, probes: Path = PROBES) -> dict[str, np.ndarray]:
    """Name → lat-long radiance (height, 2·height, 3) float32."""
    maps = {"sky": load_environment("sky", height), "panels": load_environment("panels", height)}
    for path in sorted(probes.glob("*.exr")) if probes.is_dir() else []:
        maps[path.stem] = cv2.resize(
            load_environment(f"file:{path}"), (2 * height, height), interpolation=cv2.INTER_AREA
        )
    return maps


def _weighted_lobe(radiance: np.ndarray, axes: np.ndarray, shape) -> np.ndarray:
    height, width = radiance.shape[:2]
    directions = latlong_directions(width, height).reshape(-1, 3)
    power = radiance.astype(np.float64).reshape(-1, 3) * latlong_solid_angles(width, height).reshape(-1, 1)
    chunks = np.array_split(axes, max(1, len(axes) // 100))
    return np.concatenate([shape(np.maximum(chunk @ directions.T, 0.0)) @ power for chunk in chunks])


def exact_irradiance(radiance: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """E(n) (M, 3) at unit normals (M, 3) from every texel of the map."""
    return _weighted_lobe(radiance, normals, lambda cosine: cosine)


def exact_lobe(radiance: np.ndarray, reflections: np.ndarray, shininess: float) -> np.ndarray:
    """∫ L max(0, r·ω)^n dΩ (M, 3) at unit reflection vectors (M, 3) from every texel."""
    return _weighted_lobe(radiance, reflections, lambda cosine: cosine**shininess)


def sun_error_deg(radiance: np.ndarray, sky: np.ndarray, sun: np.ndarray, within_deg: float = 3.0) -> float:
    """Angle between a sun's true direction and the power centroid of what a map holds above
    the sunless ``sky`` (same size) within ``within_deg`` of it."""
    height, width = radiance.shape[:2]
    directions = latlong_directions(width, height)
    excess = np.clip(radiance[..., 0].astype(np.float64) - sky[..., 0], 0.0, None)
    excess *= latlong_solid_angles(width, height) * (directions @ sun > np.cos(np.radians(within_deg)))
    centroid = (excess[..., None] * directions).sum(axis=(0, 1))
    centroid /= np.linalg.norm(centroid)
    return float(np.degrees(np.arccos(min(centroid @ sun, 1.0))))


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles in degrees between unit vectors (…, 3)."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def subject_interior(mask: np.ndarray, part: np.ndarray) -> np.ndarray:
    """The fake subject's pixels off its silhouette ring and off the creases where two of its
    ellipsoids meet: there the true normal jumps and any stencil straddles it."""
    ring = np.ones((3, 3), np.uint8)
    inner = cv2.erode(mask.astype(np.uint8), ring).astype(bool)
    for value in np.unique(part[mask]):
        region = (part == value).astype(np.uint8)
        inner &= ~(cv2.dilate(region, ring).astype(bool) & ~region.astype(bool))
    return inner


@dataclass(frozen=True)
class CropBox:
    """Where a real mirror-ball photo's circle must lie: the image less its crop margins (pixels)."""

    left: int
    right: int
    top: int
    bottom: int

    @property
    def centre(self) -> tuple[float, float]:
        return (self.left + self.right) / 2, (self.top + self.bottom) / 2

    @property
    def half_size(self) -> float:
        return min(self.right - self.left, self.bottom - self.top) / 2


def _number(pattern: str, text: str) -> int:
    found = re.search(pattern, text)
    if found is None:
        raise ValueError(f"params.txt has no {pattern!r} in {text!r}")
    return int(found.group(1))


def crop_boxes(folder: Path) -> dict[str, CropBox]:
    """File name → :class:`CropBox`, read from the folder's ``params.txt`` (a JavaScript-like list
    of objects with ``path``, ``width``, ``height`` and ``crop: {top, bot, left, right}``)."""
    boxes = {}
    text = (folder / "params.txt").read_text()
    for entry in re.split(r"\n\s*\}\s*\n", text):
        path = re.search(r'path:\s*"([^"]+)"', entry)
        if path is None:
            continue
        width = _number(r'width:\s*"?(\d+)', entry)
        height = _number(r'height:\s*"?(\d+)', entry)
        margin = {
            k: _number(rf"{k}:\s*(\d+)", entry.split("crop")[1]) for k in ("top", "bot", "left", "right")
        }
        boxes[Path(path.group(1)).name] = CropBox(
            margin["left"], width - margin["right"], margin["top"], height - margin["bot"]
        )
    return boxes
