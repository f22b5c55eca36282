"""Relight the subject with the Phong model of the paper's eq. 4 (:mod:`station.subject.phong`):
the relight stage, on OpenCL or in the float64 reference.

Only pixels with a valid normal are shaded; the others are 0 and masked. The specular term
takes the prefiltered path when the stage is given a specular map, else the point lights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import NormalMap, RelitFrame, SpecularMap
from station.core.registry import BACKENDS, check_choice
from station.subject.phong import (
    DIFFUSE_PATHS,
    ORTHOGRAPHIC_VIEW,
    SPECULAR_PATHS,
    VIEW_MODELS,
    diffuse_path,
    phong,
    sh9_of,
)
from station.subject.phong_opencl import OpenClPhong

__all__ = ["RelightSettings", "RelightStage"]


@dataclass(frozen=True)
class RelightSettings:
    """``[relight]``: where and by which paths eq. 4 is evaluated."""

    backend: str = "opencl"
    """Where eq. 4 is evaluated: one of :data:`~station.core.registry.BACKENDS` (numpy is the float64
    reference)."""
    view: str = "perspective"
    """One of :data:`~station.subject.phong.VIEW_MODELS`: V towards the camera per pixel, or one V for
    all (cheaper)."""
    diffuse: str = "irradiance"
    """One of :data:`~station.subject.phong.DIFFUSE_PATHS`: the irradiance map (the loop makes
    one per probe) was 0.04–0.16% off on the 8 real probes and the fakes in 1.1–1.7 ms, where
    128 median-cut lights were 0.24–1.31% and variance minimisation 0.07–0.30% in ~17 ms
    (``station report``'s ``real_probes`` sweep, ``station bench lights``). A light set without a map
    takes the lights (:func:`~station.subject.phong.diffuse_path`)."""
    specular: str = "prefiltered"
    """One of :data:`~station.subject.phong.SPECULAR_PATHS`: the loop builds a prefiltered map
    per probe for ``prefiltered``, and culls the lights knowing they carry the specular for ``lights``."""

    def __post_init__(self) -> None:
        check_choice("relight backend", self.backend, BACKENDS)
        check_choice("view model", self.view, VIEW_MODELS)
        DIFFUSE_PATHS.check(self.diffuse)
        SPECULAR_PATHS.check(self.specular)


class RelightStage:
    """(SubjectFrame, NormalMap, LightSet[, SpecularMap]) → :class:`RelitFrame`, on OpenCL
    (``kernels/relight.cl``, float32, built for the scene's terms) or in the float64 reference."""

    name = "relight"

    def __init__(
        self,
        material: Material | None = None,
        settings: RelightSettings | None = None,
        rotation: np.ndarray | None = None,
        *,
        device: str | None = None,
    ) -> None:
        self.material = material or Material()
        self.settings = settings or RelightSettings()
        self.rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        if self.rotation.shape != (3, 3) or not np.allclose(
            self.rotation @ self.rotation.T, np.eye(3), atol=1e-6
        ):
            raise StationError("the probe-to-subject rotation must be a 3×3 rotation matrix")
        self.device = device
        self._kernels: dict[tuple[str, str, int], OpenClPhong] = {}

    def __call__(
        self, frame: SubjectFrame, normals: NormalMap, lights: LightSet, specular: SpecularMap | None = None
    ) -> RelitFrame:
        self.check(lights)
        mask = normals.valid
        where = np.flatnonzero(mask)

        def gather(image: np.ndarray) -> np.ndarray:
            return np.take(image.reshape(-1, 3), where, axis=0)

        if self.settings.backend == "opencl":
            kernel = self.opencl(lights, specular)
            view = None  # only the specular term looks at the view vector
            if kernel.uses_view:
                points = gather(normals.points_m)
                view = points * (-1.0 / np.sqrt(np.einsum("ij,ij->i", points, points)))[:, None]
            shaded = kernel(
                gather(normals.normals), view, gather(frame.texture_rgb), lights, self.rotation, specular
            )
        else:
            shaded = self._reference(
                gather(normals.normals), gather(normals.points_m), gather(frame.texture_rgb), lights, specular
            )
        if not np.all(np.isfinite(shaded)):
            raise StationError("relighting produced NaN or inf; check the lights and material")
        out = np.zeros((*mask.shape, 3), dtype=np.float32)
        out.reshape(-1, 3)[where] = shaded
        return RelitFrame(linear_rgb=out, mask=mask, sequence=frame.sequence, timestamp_s=frame.timestamp_s)

    def _reference(
        self,
        normals: np.ndarray,
        points: np.ndarray,
        albedo: np.ndarray,
        lights: LightSet,
        specular: SpecularMap | None,
    ) -> np.ndarray:
        """Eq. 4 in float64 at the gathered pixels."""
        if self.settings.view == "perspective":
            points = points.astype(np.float64)
            view = -points / np.linalg.norm(points, axis=-1, keepdims=True)
        else:
            view = np.broadcast_to(ORTHOGRAPHIC_VIEW, (len(normals), 3))
        return phong(
            normals.astype(np.float64),
            view,
            albedo.astype(np.float64),
            lights,
            self.material,
            self.rotation,
            specular_map=specular,
            diffuse=self.settings.diffuse,
        )

    def check(self, lights: LightSet) -> None:
        """Refuse a light set the settings' paths cannot use, before any work, on either backend."""
        if self.settings.diffuse == "sh9":
            sh9_of(lights)

    def opencl(self, lights: LightSet, specular: SpecularMap | None) -> OpenClPhong:
        """The OpenCL kernel built for this material and the paths these lights and map take
        (the map's height is a build option)."""
        diffuse = diffuse_path(self.settings.diffuse, lights)
        path = "prefiltered" if specular is not None else "lights"
        key = (diffuse, path, 0 if specular is None else specular.radiance.shape[0])
        if key not in self._kernels:
            self._kernels[key] = OpenClPhong(
                self.material,
                diffuse=diffuse,
                specular=path,
                map_height=key[2],
                per_pixel_view=self.settings.view == "perspective",
                device=self.device,
            )
        return self._kernels[key]
