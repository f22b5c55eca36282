"""The wall's truth and what the station shows, at the subject's pixels.

The truth at scene time t is the float64 relit subject under the camera's true environment at
t (:meth:`~station.drivers.fake_camera.FakeMirrorBallCamera.truth_layers`): every texel a
light of its own power through eq. 4 with the subject's exact normals (:class:`Scene`'s
reference). Relighting is linear in the environment, so each layer that does not change is
rendered once, and a sparse layer (the lamp, a moving sun) as the few lights it holds. What
the station shows is the published lighting through the relight's own paths at the same
pixels, so the difference is the lighting's alone, not the normals'.
"""

from __future__ import annotations

import numpy as np

from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import Lighting
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.report.scene import Scene
from station.subject.relight import RelightSettings

__all__ = ["Wall"]

SPARSE_SHARE = 0.02
"""A layer lit in fewer than this share of its texels is rendered as its own lights."""


class Wall:
    """The subject (``size``² fake user) lit by the truth (:meth:`truth`) and by a lighting
    (:meth:`shown`), both (M, 3) linear radiance at the same M pixels."""

    def __init__(
        self,
        camera: FakeMirrorBallCamera,
        material: Material,
        relight: RelightSettings,
        size: int = 48,
        env_height: int = 64,
    ) -> None:
        self.camera, self.material, self.relight, self.env_height = camera, material, relight, env_height
        subject = FakeSubject(width=size, height=size, motion=False)
        frame = subject.read()
        blank = np.zeros((env_height, 2 * env_height, 3), np.float32)
        self.scene = Scene(blank, frame, subject.truth.normals, subject.truth.part)
        self._directions = latlong_directions(2 * env_height, env_height).reshape(-1, 3)
        self._solid = latlong_solid_angles(2 * env_height, env_height).reshape(-1)
        self._dense: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def truth(self, at_s: float) -> np.ndarray:
        """The true relit subject at scene time ``at_s``."""
        total = np.zeros((len(self.scene.pixels.normals), 3))
        for weight, layer in self.camera.truth_layers(at_s, self.env_height):
            if weight != 0:
                total += weight * self._layer(layer)
        return total

    def _layer(self, layer: np.ndarray) -> np.ndarray:
        lit = np.flatnonzero(layer.reshape(-1, 3).any(axis=1))
        if len(lit) < SPARSE_SHARE * len(self._solid):
            power = layer.reshape(-1, 3)[lit].astype(np.float64) * self._solid[lit, None]
            lights = LightSet(self._directions[lit], power, self._solid[lit])
            return self.scene.render(lights, self.material)["total"]
        cached = self._dense.get(id(layer))
        if cached is None or cached[0] is not layer:
            scene = Scene(layer, self.scene.frame, self._normals(), self.scene.part)
            cached = (layer, scene.reference(self.material)["total"])
            self._dense[id(layer)] = cached
        return cached[1]

    def _normals(self) -> np.ndarray:
        """The subject's exact normals as a full image (NaN off the measured pixels)."""
        valid = self.scene.valid
        normals = np.full((*valid.shape, 3), np.nan)
        normals[valid] = self.scene.pixels.normals
        return normals

    def shown(self, lighting: Lighting) -> np.ndarray:
        """The relit subject under a published lighting, through the relight's paths."""
        return self.scene.render(
            lighting.lights, self.material, diffuse=self.relight.diffuse, specular_map=lighting.specular
        )["total"]
