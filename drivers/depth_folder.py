"""``files://DIR`` as a subject: a folder of depth frames, each with its texture and an optional mask.

Frames pair by name, as a Kinect capture stores them (``../shared/data/person``)::

    NNN_depth.png   depth: 16-bit codes × the folder's depth scale, or NNN_depth.exr in metres
    NNN.jpg         texture (or .png; sRGB, linearised), optional: white without one
    NNN_mask.jpg    mask (or .png; above half range = subject), optional
    camera.xml      the depth camera's lens (OpenCV FileStorage), or NNN_camera.xml per frame

The depth scale (metres per stored unit) comes from the folder's ``subject.toml``
(``depth_scale = 0.001``) or the URI's ``depth_scale=``, in that order of strength: the URI
wins. An EXR holds metres and needs none. A folder of 16-bit depth that gives no scale is read
as millimetres only where nothing else fits: over the readings of its first frames that have
any, the largest, taken as metres, lies beyond :data:`~.depth_image.MAX_DEPTH_M` and, taken as
millimetres, within it, and the median is where a user stands (:data:`TYPICAL_MM`, 0.3–4.5 m), so
units 10× finer (TUM's 1/5000 m, a D405's 0.1 mm) are refused, not read as millimetres. That
choice is announced once in the log, naming the readings and how to state the scale, so it is
never silent; any other unscaled integer depth is refused. A per-frame ``NNN_camera.xml`` wins
over the folder's ``camera.xml``. ``pace=30`` plays 30 frames a second
(default: as fast as read), ``loop=1`` starts again after the last frame.
"""

from __future__ import annotations

import logging
import time
import tomllib
from pathlib import Path

import numpy as np

from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.imageio import read_image
from station.core.lens_file import read_lens_file
from station.drivers.camera import DepthSource
from station.drivers.depth_image import MAX_DEPTH_M, read_depth_frame
from station.drivers.replay import PlaybackCursor

__all__ = ["DEPTH_SUFFIXES", "DepthFolder", "is_depth_folder"]

log = logging.getLogger(__name__)

DEPTH_SUFFIXES = ("_depth.png", "_depth.tif", "_depth.tiff", "_depth.exr")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".exr")
SETTINGS_FILE = "subject.toml"
LENS_FILE = "camera.xml"
MILLIMETRE = 0.001
SCALE_OPTION = f"?depth_scale= (or depth_scale in {SETTINGS_FILE})"
"""How a depth folder's scale is given, for the sentences of the shared depth reader."""
TYPICAL_MM = (300.0, 4500.0)
"""Where a user in front of a depth camera stands, in millimetres: the median reading that lets
unscaled 16-bit depth be taken as millimetres (10× smaller or larger units fall outside)."""
INFERENCE_FRAMES = 3


class DepthFolder(DepthSource):
    """The frames of a depth folder in name order (see the module docstring)."""

    def __init__(
        self, folder: str, *, depth_scale: float | None = None, pace: float = 0.0, loop: bool = False
    ) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise StationError(f"files://{folder}: folder {self.folder} does not exist")
        if not (pace >= 0 and np.isfinite(pace)):
            raise StationError(
                f"files://{folder}: pace={pace} must be frames per second (0: as fast as read)"
            )
        self.depth_paths = _depth_paths(self.folder)
        if not self.depth_paths:
            raise StationError(
                f"files://{folder}: no depth frames (NNN_depth.png or NNN_depth.exr) in {self.folder}"
            )
        self.source_id = f"files:{self.folder.name}"
        self.paced = pace > 0
        self.depth_scale = self._depth_scale(depth_scale)
        stamps = [k / pace if pace > 0 else 0.0 for k in range(len(self.depth_paths))]
        self._cursor = PlaybackCursor(
            self.source_id, stamps, pace=pace > 0, loop=loop, loop_gap_s=1 / pace if pace > 0 else None
        )

    def read(self) -> SubjectFrame:
        index = self._cursor.next_index()
        path = self.depth_paths[index]
        stem = path.name[: -len(next(s for s in DEPTH_SUFFIXES if path.name.lower().endswith(s)))]
        frame = read_depth_frame(
            str(path),
            self.depth_scale,
            read_lens_file(self._lens_path(stem)),
            _companion(self.folder, stem, ""),
            _companion(self.folder, stem, "_mask"),
            scale_option=SCALE_OPTION,
        )
        return SubjectFrame(
            depth_m=frame.depth_m.astype(np.float32),
            texture_rgb=frame.texture_rgb,
            intrinsics=frame.intrinsics,
            timestamp_s=time.monotonic(),
            sequence=self._cursor.passes * len(self.depth_paths) + index,
            source_id=self.source_id,
        )

    def _lens_path(self, stem: str) -> Path:
        for path in (self.folder / f"{stem}_camera.xml", self.folder / LENS_FILE):  # the frame's own first
            if path.is_file():
                return path
        raise StationError(
            f"files://{self.folder}: no {LENS_FILE} (or {stem}_camera.xml) gives the depth camera's lens"
        )

    def _depth_scale(self, given: float | None) -> float | None:
        """The metres per stored unit: the URI's, the folder's ``subject.toml``'s, or (16-bit depth
        that only millimetres fit) millimetres, announced; None for float depth in metres."""
        if given is None:
            given = _settings_scale(self.folder / SETTINGS_FILE)
        if given is not None:
            if not (np.isfinite(given) and given > 0):
                raise StationError(
                    f"files://{self.folder}: depth_scale={given} must be positive metres per unit"
                )
            return given
        readings = _sample_readings(self.depth_paths[:INFERENCE_FRAMES])
        if readings is None:
            return None
        largest, median = float(readings.max()), float(np.median(readings))
        if (
            largest > MAX_DEPTH_M
            and largest * MILLIMETRE <= MAX_DEPTH_M
            and TYPICAL_MM[0] <= median <= TYPICAL_MM[1]
        ):
            log.warning(
                "files://%s gives no depth scale; its 16-bit depth reads up to %d (median %d), which only "
                "millimetres fit (%.2f m), so it is read as millimetres: state it with %s "
                "(depth_scale = 0.001) or ?depth_scale=",
                self.folder,
                largest,
                median,
                largest * MILLIMETRE,
                SETTINGS_FILE,
            )
            return MILLIMETRE
        raise StationError(
            f"files://{self.folder} stores integer depth (up to {largest:g}) with no unit: give its metres "
            f"per unit in {self.folder / SETTINGS_FILE} (depth_scale = 0.001 for millimetres) or as "
            "?depth_scale="
        )


def _sample_readings(paths: list[Path]) -> np.ndarray | None:
    """The non-zero readings of the first frames that have any (None: float depth, in metres);
    8-bit frames are refused here, before any unit is guessed for them."""
    readings = []
    for path in paths:
        stored = read_image(path)
        if not np.issubdtype(stored.dtype, np.integer):
            return None
        if stored.dtype == np.uint8:
            raise StationError(f"{path} is an 8-bit image, not depth: give 16-bit depth or an EXR in metres")
        readings.append(stored[..., 0][stored[..., 0] > 0])
    found = np.concatenate(readings)
    return found if found.size else np.zeros(1)


def is_depth_folder(folder: str) -> bool:
    """True for a folder that holds depth frames (a subject), not a bracket of one view."""
    return Path(folder).is_dir() and bool(_depth_paths(Path(folder)))


def _depth_paths(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.name.lower().endswith(DEPTH_SUFFIXES) and p.is_file())


def _settings_scale(path: Path) -> float | None:
    """``depth_scale`` from a folder's ``subject.toml``, if the file is there."""
    if not path.is_file():
        return None
    try:
        settings = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise StationError(f"{path} is not valid TOML: {error}") from None
    unknown = sorted(set(settings) - {"depth_scale"})
    if unknown:
        raise StationError(f"{path} has no setting {unknown[0]!r}; it takes depth_scale")
    scale = settings.get("depth_scale")
    if scale is not None and (isinstance(scale, bool) or not isinstance(scale, int | float)):
        raise StationError(f"{path}: depth_scale = {scale!r} is not a number of metres per unit")
    return None if scale is None else float(scale)


def _companion(folder: Path, stem: str, tail: str) -> str | None:
    """The image ``STEM{tail}.jpg`` (or another image suffix) beside a depth frame, if any."""
    for suffix in IMAGE_SUFFIXES:
        for name in (f"{stem}{tail}{suffix}", f"{stem}{tail}{suffix.upper()}"):
            if (folder / name).is_file():
                return str(folder / name)
    return None
