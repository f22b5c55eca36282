"""Where ``realsense://`` frames come from (:mod:`station.drivers.realsense` processes them): a
live camera or a recording, each driving librealsense's pipeline, behind :class:`FrameFeed`, the
seam the tests fill with librealsense's ``software_device``.

pyrealsense2 is imported only here, lazily (:func:`librealsense`), so the rest of the station never
needs it. The station pins pyrealsense2 2.56 (2.56.5.9235), whose recorder writes ROS 1 ``.bag``
files, the recordings users have; 2.58 and later write ROS 2 ``.db3`` only.
"""

from __future__ import annotations

import time
from contextlib import suppress
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

from station.core.errors import StationError

__all__ = ["RECORDING_SUFFIXES", "CameraFeed", "FrameFeed", "RecordingFeed", "connected_cameras"]
__all__ += ["DB3_FROM", "librealsense", "librealsense_version", "version_at_least"]

INSTALL = "pip install 'station[realsense]'"
"""How to get pyrealsense2, named wherever it is missing."""
RECORDING_SUFFIXES = (".bag", ".db3")
"""The recordings librealsense plays: ROS 1 bags, and ROS 2 SQLite from :data:`DB3_FROM` on."""
DB3_FROM = (2, 58)
"""The first librealsense that reads ``.db3`` recordings, and whose recorder writes nothing else."""
LOOP_POLL_MS = 50
"""How often a looped recording that delivers nothing is asked whether it has played out."""


def librealsense() -> Any:
    """The ``pyrealsense2`` module, or the one sentence that says how to install it."""
    try:
        import pyrealsense2
    except ImportError:
        raise StationError(
            f"realsense:// sources need librealsense's Python wrapper pyrealsense2: {INSTALL}"
        ) from None
    return pyrealsense2


def librealsense_version() -> str:
    """pyrealsense2's version, ``"2.56.5.9235"``: its ``__version__`` where it has one (2.56 has
    none), else its distribution's (``pyrealsense2``, or a rebuild such as ``pyrealsense2-beta``)."""
    version = getattr(librealsense(), "__version__", None)
    if isinstance(version, str):
        return version
    for name in metadata.packages_distributions().get("pyrealsense2", ["pyrealsense2"]):
        with suppress(metadata.PackageNotFoundError):
            return metadata.version(name)
    return "unknown"


def version_at_least(version: str, release: tuple[int, int]) -> bool:
    """Whether ``version`` (:func:`librealsense_version`) is ``release`` or later; an unknown one is not."""
    parts = version.split(".")[:2]
    return all(part.isdigit() for part in parts) and tuple(map(int, parts)) >= release


class FrameFeed(Protocol):
    """Where framesets come from: a stream that starts, delivers and stops, any number of times;
    ``name`` names it in messages, ``paced`` is True when frames come on its own clock, ``live``
    when it is a device (whose silence is a disconnect; a recording's is a pause in it)."""

    name: str
    paced: bool
    live: bool

    def start(self) -> Any:
        """Start depth and colour; the ``rs.device`` that streams, or a StationError saying why not."""

    def wait_for_frames(self, timeout_ms: int) -> Any:
        """The next ``rs.composite_frame``; librealsense's RuntimeError when none came in time."""

    def ended(self) -> bool:
        """Whether a finite stream (a recording) has played out."""

    def stop(self) -> None:
        """Stop streaming, if it streams."""


def connected_cameras() -> list[tuple[str, str]]:
    """(serial, description) of each RealSense camera librealsense sees, first to last."""
    rs = librealsense()
    try:
        devices = rs.context().query_devices()
    except RuntimeError as error:
        raise StationError(f"librealsense cannot list its cameras ({error})") from None
    found = []
    try:  # a camera still enumerating (just plugged in) can fail any query
        for device in devices:
            described = [device.get_info(rs.camera_info.name)]
            for info, label in (
                (rs.camera_info.firmware_version, "firmware"),
                (rs.camera_info.usb_type_descriptor, "USB"),
            ):
                if device.supports(info):
                    described.append(f"{label} {device.get_info(info)}")
            found.append((device.get_info(rs.camera_info.serial_number), ", ".join(described)))
    except RuntimeError as error:
        raise StationError(f"librealsense cannot describe its cameras ({error})") from None
    return found


class _PipelineFeed:
    """What both feeds share: librealsense's pipeline, read and stopped."""

    paced = True
    live = True
    _pipeline: Any = None

    def wait_for_frames(self, timeout_ms: int) -> Any:
        return self._pipeline.wait_for_frames(timeout_ms)

    def ended(self) -> bool:
        return False

    def stop(self) -> None:
        pipeline, self._pipeline = self._pipeline, None
        if pipeline is not None:
            with suppress(RuntimeError):  # a camera already unplugged has nothing left to stop
                pipeline.stop()


class CameraFeed(_PipelineFeed):
    """A live camera: depth Z16 and colour RGB8 at one size and rate, recorded to ``record_to``
    (librealsense's recorder) when given."""

    def __init__(
        self,
        serial: str,
        *,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        record_to: Path | None = None,
    ) -> None:
        if not (width > 0 and height > 0 and fps > 0):
            raise StationError(
                f"realsense://{serial}: width={width}, height={height}, fps={fps} must be positive"
            )
        self.serial, self.width, self.height, self.fps = serial, width, height, fps
        self.record_to = record_to
        self.name = f"realsense:{serial or 'first camera'}"

    def _chosen_serial(self) -> str:
        """The serial asked for, or the first connected; refused when it is not connected."""
        found = connected_cameras()
        if not found:
            raise StationError("no RealSense camera is connected")
        if self.serial and self.serial not in dict(found):
            listed = "; ".join(f"{serial} ({described})" for serial, described in found)
            raise StationError(
                f"no RealSense camera with serial {self.serial} is connected; connected: {listed}"
            )
        return self.serial or found[0][0]

    def start(self) -> Any:
        rs = librealsense()
        serial = self._chosen_serial()
        self.name = f"realsense:{serial}"
        config = rs.config()
        config.enable_device(serial)
        config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        config.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        if self.record_to is not None:
            config.enable_record_to_file(str(self.record_to))
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as error:
            size = f"{self.width}×{self.height}, {self.fps} fps"
            raise StationError(
                f"RealSense {serial} cannot stream depth and colour at {size} ({error})"
            ) from None
        self._pipeline = pipeline
        return profile.get_device()


class RecordingFeed(_PipelineFeed):
    """A recording, once or looped, at the recorded pace or as fast as read; a ``.db3`` only from
    librealsense :data:`DB3_FROM` on. librealsense reads the file as soon as the first stream
    starts: 2.56 lost the first frame in every start, and the next one or two in one in ten at the
    recorded pace (2.59
    lost first frames or ran depth ahead of colour in one start in ten to thirty). Paused until
    both have started, 2.56 gave every frame in 400 test starts at either pace (bar one at the
    recorded pace under full CPU load, whose blank first frame gave way to the next), none
    stalling (2.59 at ``pace=0`` stalled 10 s, its flush timeout, in one in about twenty). A loop
    is a restart: ``repeat_playback`` stalled, and crashed on stop, in 2.59, and in 2.56 drops
    the first frame and repeats the last."""

    live = False

    def __init__(self, path: str, *, loop: bool = False, pace: bool = True) -> None:
        self.path, self.loop, self.paced = Path(path), loop, pace
        self.name = f"realsense:{self.path.name}"
        self._playback: Any = None

    def start(self) -> Any:
        rs = librealsense()
        if not self.path.is_file():
            raise StationError(f"recording {self.path} does not exist")
        version = librealsense_version()
        if self.path.suffix == ".db3" and version != "unknown" and not version_at_least(version, DB3_FROM):
            raise StationError(
                f"{self.path} is a ROS 2 recording, which librealsense plays from "
                f"{'.'.join(map(str, DB3_FROM))} on, and this is {version}"
            )
        config = rs.config()
        config.enable_device_from_file(str(self.path), repeat_playback=False)
        config.enable_stream(rs.stream.depth)
        config.enable_stream(rs.stream.color)
        pipeline = rs.pipeline()
        try:
            playback = config.resolve(rs.pipeline_wrapper(pipeline)).get_device().as_playback()
            playback.set_real_time(self.paced)  # before the start, so no frame plays at the other pace
            playback.pause()  # until both streams have started, or the first started runs ahead
            device = pipeline.start(config).get_device()
            playback.resume()
        except RuntimeError as error:
            raise StationError(
                f"librealsense cannot play depth and colour from {self.path} ({error})"
            ) from None
        self._pipeline, self._playback = pipeline, playback
        return device

    def wait_for_frames(self, timeout_ms: int) -> Any:
        """The next frameset; a loop starts the recording again once it has played out."""
        if not self.loop:
            return super().wait_for_frames(timeout_ms)
        deadline = time.monotonic() + timeout_ms / 1000
        while True:
            arrived, frameset = self._pipeline.try_wait_for_frames(min(timeout_ms, LOOP_POLL_MS))
            if arrived:
                return frameset
            if self._played_out():
                self.stop()
                self.start()
            elif time.monotonic() > deadline:
                raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")

    def _played_out(self) -> bool:
        return self._playback.current_status() == librealsense().playback_status.stopped

    def ended(self) -> bool:
        return not self.loop and self._played_out()
