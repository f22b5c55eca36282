"""Silhouettes by background subtraction, the input of the image-based visual hull (Matusik,
Buehler, Raskar, Gortler & McMillan 2000, "Image-Based Visual Hulls").

:class:`SilhouetteStage` turns one capture of the rig (a uint8 sRGB image per camera) into
:class:`Views`: per camera a boolean silhouette and the linear RGB colours, both undistorted to
the pinhole model of the camera's own K (``cv2.initUndistortRectifyMap`` once per camera,
``cv2.remap`` per frame, on the codes before anything else, so plate and frame go through the
same resampling), which is what the hull's depth and texture stages project into.

Methods (:data:`SILHOUETTE_METHODS`), each building a per-camera model from the camera's plate,
its thresholds in units of the sensor noise σ (:mod:`station.subject.hull.background`):

- ``plate`` (:mod:`station.subject.hull.plate`): Horprasert, Harwood & Davis 1999, "A
  Statistical Approach for Real-time Robust Background Subtraction and Shadow Detection": a
  pixel's brightness and chromaticity distortion against the plate, so that a shadow, which
  scales the background's light, stays background.
- ``mog2`` (:mod:`station.subject.hull.mog2`): Zivkovic 2004, "Improved Adaptive Gaussian
  Mixture Model for Background Subtraction", as OpenCV's MOG2, learned from the plate (or,
  without plates, from the frames themselves).

Each raw foreground is then cleaned, the same for both (:mod:`station.subject.hull.cleaning`):
opened, closed, rid of small blobs, and with the holes it encloses filled.

Cost, 8 views of 640×480 on this 2-core machine: about 12 ms (65 ms in float arithmetic over
whole frames): per camera about 1 ms for the ``plate`` model (its distortions only where
its prefilter lets a pixel through, 6% of the fake rig's frames; the noise every
:data:`~station.subject.hull.plate.NOISE_REFRESH_FRAMES` frames), 0.5 ms of cleaning (on the
silhouette's box) and 0.3 ms of the colours' lookup, the cameras on a thread per core.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from station.core.colour import srgb_to_linear
from station.core.errors import StationError
from station.core.registry import Method, Registry
from station.core.rig import Rig, RigCamera
from station.subject.hull.background import Foreground
from station.subject.hull.cleaning import clean_silhouette
from station.subject.hull.mog2 import mog2_model
from station.subject.hull.plate import plate_model

__all__ = ["SILHOUETTE_METHODS", "SilhouetteSettings", "SilhouetteStage", "Views"]

_LINEAR = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)
"""Linear value of each sRGB code, a lookup table for the colours."""


@dataclass(frozen=True)
class Views:
    """One capture of the rig as the hull's depth and texture stages take it, per rig camera in
    the rig's order, both undistorted to the pinhole model of the camera's K."""

    silhouettes: tuple[np.ndarray, ...]
    """bool (H, W): where the subject is."""
    colours: tuple[np.ndarray, ...]
    """float32 (H, W, 3): linear RGB, for texturing."""

    def __post_init__(self) -> None:
        if len(self.silhouettes) != len(self.colours):
            raise StationError(
                f"views hold {len(self.silhouettes)} silhouettes but {len(self.colours)} colour images"
            )

    @property
    def silhouette_px(self) -> tuple[int, ...]:
        """How many pixels each camera's silhouette covers (all 0: nobody is in the rig)."""
        return tuple(int(np.count_nonzero(s)) for s in self.silhouettes)


SILHOUETTE_METHODS: Registry[Callable[..., Foreground]] = Registry(
    "silhouette method",
    Method(
        "plate",
        plate_model,
        "Horprasert, Harwood & Davis 1999: brightness and chromaticity distortion against a plate",
    ),
    Method("mog2", mog2_model, "Zivkovic 2004: OpenCV's adaptive Gaussian mixture, learned from the plate"),
)
"""Background models by name; each takes a camera's plate and the settings' knobs it names."""


@dataclass(frozen=True)
class SilhouetteSettings:
    """The background model and how its raw foreground is cleaned."""

    method: str = "plate"
    """One of :data:`SILHOUETTE_METHODS`."""
    threshold_sigmas: float = 4.0
    """How far from the plate, in noise σ, a pixel must be to be subject (MOG2: its square)."""
    shadow_ratio: float = 0.7
    """The darkest a shadow makes the plate, as a fraction of its codes (0.7: about 0.43 of the
    linear light); a pixel darker still, with the plate's chromaticity, is subject (a black
    shirt). It trades shadows for holes: a subject of the plate's own colour within the band is
    lost. A plate patch at a fraction of the light (``test_silhouettes.py``'s shadow) is taken
    as subject (``plate``) at 0.3 of it from a ratio of 0.7 up, at 0.35 from 0.75, at 0.4 from
    0.8, at 0.5 from 0.85 (88%, all from 0.9). On the fake rig (8 views of 640×480, σ = 2
    codes) the camouflage (shirt-coloured panels behind the shirt, whose darkest shading is
    0.76 of the panel's codes) keeps an IoU per view of 0.62–0.91 (median 0.76) up to 0.77,
    0.80–0.93 (0.90) at 0.8, 0.81–0.98 (0.94) at 0.9 and 0.84–1.00 (0.97) at 1. MOG2's band
    loses the half-light shadow from 0.8. The default keeps
    shadows down to 0.4 of the light, since a floor shadow is seen by every view at one place
    and so enters the hull, while a backdrop can be chosen unlike the clothes; a site with soft
    light and users in the backdrop's colour may take 0.8 (``plate``)."""
    noise_codes: float | None = None
    """The sensor noise σ of frame − plate in codes, or None to measure it
    (:func:`~station.subject.hull.background.noise_sigma_codes`)."""
    mog2_plate_frames: int = 10
    """How many times MOG2 is shown the plate to learn it."""
    open_px: int = 1
    """Radius of the opening that removes speckle (0: none)."""
    close_px: int = 3
    """Radius of the closing that fills cracks (0: none)."""
    min_blob_fraction: float = 0.002
    """Connected components smaller than this fraction of the image are dropped."""
    fill_holes: bool = True
    """Fill background enclosed by the silhouette."""

    def __post_init__(self) -> None:
        SILHOUETTE_METHODS.check(self.method)
        if not self.threshold_sigmas > 0:
            raise StationError(f"silhouette threshold {self.threshold_sigmas} σ must be positive")
        if not 0 < self.shadow_ratio <= 1:
            raise StationError(f"shadow ratio {self.shadow_ratio} must lie in (0, 1]")
        if self.noise_codes is not None and not self.noise_codes > 0:
            raise StationError(f"noise σ {self.noise_codes} codes must be positive")
        if self.mog2_plate_frames < 1:
            raise StationError(f"MOG2 needs the plate at least once, not {self.mog2_plate_frames} times")
        if self.open_px < 0 or self.close_px < 0:
            raise StationError(f"open_px {self.open_px} and close_px {self.close_px} must not be negative")
        if not 0 <= self.min_blob_fraction < 1:
            raise StationError(f"min_blob_fraction {self.min_blob_fraction} must lie in [0, 1)")


class SilhouetteStage:
    """One capture of the rig (uint8 sRGB (H, W, 3) per camera, in the rig's order) → :class:`Views`.

    ``backgrounds`` holds one plate per camera, like its images (a driver reads them, as
    ``station.drivers.rig_frames.read_plate``). None is for ``mog2`` alone, which then learns the
    background from the frames, so the first ones must show the empty scene.

    The cameras are worked on by a thread per core (OpenCV and numpy's array work releases the
    GIL), each camera's model by one thread at a time.
    """

    name = "silhouettes"

    def __init__(
        self,
        rig: Rig,
        backgrounds: Sequence[np.ndarray] | None,
        settings: SilhouetteSettings | None = None,
    ) -> None:
        self.rig = rig
        self.settings = s = settings or SilhouetteSettings()
        self._maps = [_undistortion(camera) for camera in rig.cameras]
        if backgrounds is None:
            if s.method != "mog2":
                raise StationError(
                    f"silhouette method {s.method!r} needs a background plate for every camera, "
                    "and none were given"
                )
            plates: list[np.ndarray | None] = [None] * len(rig.cameras)
        else:
            _check_images(rig, backgrounds, "background plate")
            plates = [_undistorted(plate, maps) for plate, maps in zip(backgrounds, self._maps, strict=True)]
        knobs = dataclasses.asdict(s)
        self._models = [SILHOUETTE_METHODS.call(s.method, plate, **knobs) for plate in plates]
        self._workers = ThreadPoolExecutor(min(len(rig.cameras), os.cpu_count() or 1), "silhouettes")

    def __call__(self, images: Sequence[np.ndarray]) -> Views:
        _check_images(self.rig, images, "image")
        views = list(self._workers.map(self._view, images, self._maps, self._models))
        return Views(tuple(view[0] for view in views), tuple(view[1] for view in views))

    def _view(
        self, image: np.ndarray, maps: tuple[np.ndarray, np.ndarray] | None, model: Foreground
    ) -> tuple[np.ndarray, np.ndarray]:
        """One camera's silhouette and linear colours."""
        s = self.settings
        codes = _undistorted(image, maps)
        silhouette = clean_silhouette(
            model(codes),
            open_px=s.open_px,
            close_px=s.close_px,
            min_blob_fraction=s.min_blob_fraction,
            fill_holes=s.fill_holes,
        )
        return silhouette, cv2.LUT(codes, _LINEAR)


def _check_images(rig: Rig, images: Sequence[np.ndarray], what: str) -> None:
    """One uint8 RGB array per camera, each of its camera's size; else the sentence naming it."""
    if len(images) != len(rig.cameras):
        raise StationError(f"the rig has {len(rig.cameras)} cameras but {len(images)} {what}s came")
    for camera, image in zip(rig.cameras, images, strict=True):
        k = camera.intrinsics
        shape = np.shape(image)
        if shape != (k.height, k.width, 3) or np.asarray(image).dtype != np.uint8:
            size = f"{shape[1]}×{shape[0]}" if len(shape) >= 2 else f"shape {shape}"
            channels = f", {shape[2]} channels" if len(shape) == 3 else ""
            dtype = np.asarray(image).dtype
            raise StationError(
                f"camera {camera.name!r}: the {what} is {size}{channels} {dtype}, "
                f"but the camera is {k.width}×{k.height} uint8 RGB"
            )


def _undistortion(camera: RigCamera) -> tuple[np.ndarray, np.ndarray] | None:
    """The remap tables from the camera's pinhole image to its lens's, or None for no distortion."""
    if not any(camera.distortion):
        return None
    k = camera.intrinsics
    K = camera.matrix
    distortion = np.asarray(camera.distortion, np.float64)
    map_xy, map_fraction = cv2.initUndistortRectifyMap(
        K, distortion, None, K, (k.width, k.height), cv2.CV_16SC2
    )
    return map_xy, map_fraction


def _undistorted(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """``image`` resampled to the pinhole model (bilinear; outside the lens's image, black)."""
    if maps is None:
        return np.ascontiguousarray(image)
    return cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
