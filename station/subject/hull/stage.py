"""One rig capture → the user as a :class:`~station.core.frames.SubjectFrame` in the virtual camera:
silhouettes, the image-based visual hull's depth, and the texture blended from the views
(Matusik, Buehler, Raskar, Gortler and McMillan 2000, "Image-Based Visual Hulls").

The frame's depth is the hull's z in the virtual camera, NaN where its ray meets no hull, so
every later stage (normals, relight) runs only on the hull's pixels. Each sub-stage's time of
the last capture is kept in ``times_ms``, for the live loop's and the bench's tables.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.rig import Rig, RigCapture
from station.subject.hull.depth import HullDepthSettings, HullDepthStage
from station.subject.hull.silhouettes import SilhouetteSettings, SilhouetteStage
from station.subject.hull.texture import HullTextureStage, TextureSettings

__all__ = ["EmptyCaptureError", "HullSettings", "HullStage"]


class EmptyCaptureError(StationError):
    """A view of a capture shows no one: there is no hull to compute."""


@dataclass(frozen=True)
class HullSettings:
    """The three sub-stages' settings, each with its defaults in its own module."""

    silhouettes: SilhouetteSettings = field(default_factory=SilhouetteSettings)
    depth: HullDepthSettings = field(default_factory=HullDepthSettings)
    texture: TextureSettings = field(default_factory=TextureSettings)


class HullStage:
    """Silhouettes → hull depth → texture for each capture of one rig."""

    name = "hull"

    def __init__(
        self, rig: Rig, backgrounds: Sequence[np.ndarray] | None, settings: HullSettings | None = None
    ) -> None:
        self.rig = rig
        self.settings = s = settings or HullSettings()
        self.silhouettes = SilhouetteStage(rig, backgrounds, s.silhouettes)
        self.depth = HullDepthStage(rig, s.depth)
        self.texture = HullTextureStage(rig, s.texture)
        self.times_ms: dict[str, float] = {}

    def __call__(self, capture: RigCapture, source_id: str = "hull") -> SubjectFrame:
        """The user seen from the virtual camera in ``capture``; a one-sentence
        :class:`EmptyCaptureError` when a view shows no one (the hull would be empty)."""
        views = self._timed("silhouettes", lambda: self.silhouettes(capture.images))
        empty = [c.name for c, s in zip(self.rig.cameras, views.silhouettes, strict=True) if not s.any()]
        if len(empty) == len(self.rig.cameras):
            raise EmptyCaptureError(
                f"capture {capture.sequence}: the silhouette is empty in every one of the "
                f"{len(empty)} views (are the background plates of this scene? is anyone there?)"
            )
        if empty:  # the hull is the cones' intersection: one empty view leaves none
            raise EmptyCaptureError(
                f"capture {capture.sequence}: the silhouette is empty in {', '.join(empty)} of the "
                f"{len(views.silhouettes)} views, so there is no hull (does that camera see the volume?)"
            )
        depth = self._timed("depth", lambda: self.depth(views.silhouettes))
        texture = self._timed("texture", lambda: self.texture(views, depth))
        return SubjectFrame(
            depth_m=depth,
            texture_rgb=texture,
            intrinsics=self.rig.virtual.intrinsics,
            timestamp_s=capture.timestamp_s,
            sequence=capture.sequence,
            source_id=source_id,
        )

    def empty_frame(self, capture: RigCapture, source_id: str = "hull") -> SubjectFrame:
        """A frame with nobody in it, for a capture that shows no one."""
        k = self.rig.virtual.intrinsics
        return SubjectFrame(
            depth_m=np.full((k.height, k.width), np.nan, np.float32),
            texture_rgb=np.zeros((k.height, k.width, 3), np.float32),
            intrinsics=k,
            timestamp_s=capture.timestamp_s,
            sequence=capture.sequence,
            source_id=source_id,
        )

    def _timed(self, name: str, run):
        start = time.perf_counter()
        result = run()
        self.times_ms[name] = (time.perf_counter() - start) * 1e3
        return result
