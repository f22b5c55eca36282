"""The scene every report sweep measures against: the fake subject under the sky with a sun.

Errors are taken at a reduced subject resolution (where the high-accuracy reference is
affordable), times at the loop's real size (512²). The reference relit image is an
all-pixel float64 render: every texel of the environment map a light of its own power,
through the same eq. 4 (:func:`station.subject.phong.phong`), with the subject's analytic
normals.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import EnvironmentMap
from station.drivers.environments import load_environment
from station.drivers.fake_subject import FakeSubject
from station.report.accuracy import subject_interior
from station.subject.phong import phong

__all__ = ["TERMS", "Pixels", "Scene"]

TERMS = ("diffuse", "specular", "total")


@dataclass(frozen=True)
class Pixels:
    """The subject's pixels with a normal: unit normals, unit view vectors, albedo (M, 3)."""

    normals: np.ndarray
    views: np.ndarray
    albedo: np.ndarray

    @classmethod
    def of(cls, frame: SubjectFrame, normals: np.ndarray, valid: np.ndarray) -> Pixels:
        points = frame.intrinsics.back_project(frame.depth_m)[valid]
        views = -points / np.linalg.norm(points, axis=-1, keepdims=True)
        return cls(normals[valid].astype(np.float64), views, frame.texture_rgb[valid].astype(np.float64))


REFERENCE_CHUNK = 256
"""Pixels per block of the all-texel reference render (keeps its matrices small)."""


class Scene:
    """An environment (the sky with its sun unless given), the subject at two sizes, and the
    reference renders (cached per material)."""

    @classmethod
    def sky(cls, env_height: int, subject_size: int) -> Scene:
        return cls.fake(load_environment("sky", env_height), subject_size)

    @classmethod
    def fake(cls, radiance: np.ndarray, subject_size: int) -> Scene:
        """The fake subject at ``subject_size``² under ``radiance``."""
        small = FakeSubject(width=subject_size, height=subject_size, motion=False)
        frame = small.read()
        return cls(radiance, frame, small.truth.normals, small.truth.part)

    def __init__(
        self,
        radiance: np.ndarray,
        frame: SubjectFrame,
        true_normals: np.ndarray,
        part: np.ndarray | None = None,
        stride: int = 1,
    ) -> None:
        """``true_normals`` (H, W, 3) are the subject's exact normals; the reference is taken at
        every ``stride``-th pixel each way (:attr:`valid` marks them)."""
        env_height = radiance.shape[0]
        solid = latlong_solid_angles(2 * env_height, env_height)
        self.env = EnvironmentMap(radiance, np.ones(solid.shape, bool), solid, 0)
        self.frame = frame
        self.part = part
        self.valid = np.isfinite(true_normals).all(axis=-1) & frame.mask
        sparse = np.zeros_like(self.valid)
        sparse[::stride, ::stride] = True
        self.valid &= sparse
        self.pixels = Pixels.of(frame, true_normals, self.valid)
        self._references: dict[Material, dict[str, np.ndarray]] = {}

    def interior(self) -> np.ndarray:
        """The subject's pixels off its silhouette and, where its parts are known, off the creases
        between them (:func:`~station.report.accuracy.subject_interior`); else 2 px off the silhouette."""
        if self.part is not None:
            return subject_interior(self.frame.mask, self.part)
        return cv2.erode(self.frame.mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)

    @cached_property
    def every_texel(self) -> LightSet:
        """The environment as one light per texel: the reference's light set."""
        height, width = self.env.solid_angle_sr.shape
        power = self.env.radiance.reshape(-1, 3).astype(np.float64) * self.env.solid_angle_sr.reshape(-1, 1)
        return LightSet(
            latlong_directions(width, height).reshape(-1, 3), power, self.env.solid_angle_sr.reshape(-1)
        )

    def render(self, lights: LightSet, material: Material, **paths) -> dict[str, np.ndarray]:
        """Diffuse, specular and total radiance (M, 3) of ``lights`` at the scene's pixels."""
        p = self.pixels
        matte = Material(material.ka, material.kd, 0.0, material.shininess, material.attenuation_k)
        diffuse = phong(
            p.normals, p.views, p.albedo, lights, matte, np.eye(3), diffuse=paths.get("diffuse", "lights")
        )
        total = phong(p.normals, p.views, p.albedo, lights, material, np.eye(3), **paths)
        return {"diffuse": diffuse, "specular": total - diffuse, "total": total}

    def reference(self, material: Material) -> dict[str, np.ndarray]:
        """The all-texel float64 render of the scene for ``material``."""
        if material not in self._references:
            p, lights = self.pixels, self.every_texel
            parts: dict[str, list[np.ndarray]] = {term: [] for term in TERMS}
            matte = Material(material.ka, material.kd, 0.0, material.shininess, material.attenuation_k)
            for start in range(0, len(p.normals), REFERENCE_CHUNK):
                block = slice(start, start + REFERENCE_CHUNK)
                args = (p.normals[block], p.views[block], p.albedo[block], lights)
                diffuse = phong(*args, matte, np.eye(3))
                total = phong(*args, material, np.eye(3))
                parts["diffuse"].append(diffuse)
                parts["specular"].append(total - diffuse)
                parts["total"].append(total)
            self._references[material] = {term: np.concatenate(values) for term, values in parts.items()}
        return self._references[material]
