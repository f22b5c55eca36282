"""``v4l2:///dev/videoN?width=&height=&fps=&format=``: a V4L2 webcam through OpenCV's
``CAP_V4L2`` backend, with manual exposure for brackets.

- **Format, size and fps** are set, then read back; what the device applied is kept
  (``applied``) and a difference is said once on stderr.
- **Exposure**: V4L2 takes exposure in 100 µs units and only in manual mode (OpenCV's
  ``CAP_PROP_AUTO_EXPOSURE`` = 1 on this backend). A write while auto-exposure is on is
  refused by the driver (EACCES; OpenCV's ``set`` returns False), so the camera switches to
  manual first, and again if a write is refused. The applied exposure is read back; one
  longer than the frame interval allows is clamped by the device, and reported.
- **Exposure latency**: after a change, ``exposure_latency`` frames (``station calibrate``'s
  step test measures it) are dropped; then a frame must have moved in brightness, on the
  frame's middle, by at least half the exposure step (in codes, against the last frame of
  the old exposure) before it counts; up to ``max_stale_frames`` more are dropped waiting.
- **Controls OpenCV does not expose** go through :mod:`station.drivers.v4l2_controls` (ioctls on
  the node): the exposure's real range, used to clamp before writing, and a fixed frame
  rate (``exposure_dynamic_framerate`` off).
- **Faults**: a read that fails raises :class:`~station.core.errors.CameraDisconnected`, which
  the live loop answers by :meth:`V4L2Camera.reopen` with backoff. A device that cannot be
  opened is named in one sentence with the fix (the ``video`` group, the process holding it).

Everything here talks to a *capture object* with OpenCV's ``VideoCapture`` interface
(``isOpened``, ``set``, ``get``, ``read``, ``release``), made by ``capture_factory``: the
tests inject one that models latency, clamping, EACCES and dropped frames.
"""

from __future__ import annotations

import errno
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, TypedDict

import cv2
import numpy as np

from station.core.errors import CameraDisconnected, StaleFrameError, StationError
from station.core.frames import Frame
from station.drivers.camera import DeviceCamera
from station.drivers.v4l2_controls import EXPOSURE_ABSOLUTE, EXPOSURE_AUTO_PRIORITY, V4L2Controls

__all__ = ["Capture", "V4L2Camera", "list_v4l2_devices", "open_capture", "open_error"]

EXPOSURE_UNIT_S = 1e-4
"""V4L2's exposure_time_absolute unit: 100 µs."""
MANUAL = 1
"""OpenCV's CAP_PROP_AUTO_EXPOSURE value for manual exposure on the V4L2 backend (3 is auto)."""
SYSFS = Path("/sys/class/video4linux")


class Capture(Protocol):
    """OpenCV's ``VideoCapture`` interface, as far as the driver uses it."""

    def isOpened(self) -> bool: ...  # noqa: N802 - OpenCV's name

    def set(self, prop: int, value: float) -> bool: ...

    def get(self, prop: int) -> float: ...

    def read(self) -> tuple[bool, np.ndarray | None]: ...

    def release(self) -> None: ...


class CaptureSettings(TypedDict):
    """Format, size and fps, as asked for or as the device applied them (0 or "": its own)."""

    width: int
    height: int
    fps: float
    format: str


def open_error(path: str) -> str | None:
    """Why ``path`` cannot be opened, as a sentence with the fix, or None when it can."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_NONBLOCK)
    except OSError as error:
        if error.errno == errno.ENOENT:
            return f"{path} does not exist; `station devices` lists the cameras here"
        if error.errno == errno.EACCES:
            return (
                f"permission denied on {path}: add your user to the video group "
                "(sudo usermod -aG video $USER) and log in again"
            )
        if error.errno == errno.EBUSY:
            return f"{path} is busy: another process holds it (find it with `fuser {path}`)"
        return f"cannot open {path}: {error.strerror}"
    os.close(fd)
    return None


def _opencv_capture(path: str) -> Capture:
    return cv2.VideoCapture(path, cv2.CAP_V4L2)


def open_capture(index: int) -> Capture:
    """OpenCV's capture of camera number ``index`` on the platform's default backend."""
    return cv2.VideoCapture(index)


class V4L2Camera(DeviceCamera):
    """A V4L2 camera; see the module docstring."""

    live = True

    def __init__(
        self,
        path: str,
        *,
        width: int = 0,
        height: int = 0,
        fps: float = 0.0,
        format: str = "",
        latency: int = 2,
        capture_factory: Callable[[str], Capture] | None = None,
        controls_factory: Callable[[str], V4L2Controls] | None = None,
    ) -> None:
        if format and len(format) != 4:
            raise StationError(f"format={format!r} is not a four-character code such as MJPG or YUYV")
        self.path = path
        self.source_id = f"v4l2:{path}"
        self.exposure_latency = latency
        self.requested = CaptureSettings(width=width, height=height, fps=fps, format=format)
        self._factory = capture_factory or _opencv_capture
        self._controls_factory: Callable[[str], V4L2Controls] | None = controls_factory or (
            V4L2Controls if capture_factory is None else None
        )
        self._controls: V4L2Controls | None = None
        self.exposure_range_units: tuple[int, int] | None = None
        self._capture: Capture | None = None
        self.applied = CaptureSettings(width=0, height=0, fps=0.0, format="")
        self.warnings: list[str] = []
        self._exposure_s: float | None = None
        self._last_level: float | None = None
        self._pending_step: float | None = None
        self._sequence = 0
        self._open()

    # Opening -------------------------------------------------------------------------

    def _open(self) -> None:
        if self._factory is _opencv_capture:
            problem = open_error(self.path)
            if problem:
                raise StationError(problem)
        capture = self._factory(self.path)
        if not capture.isOpened():
            raise StationError(f"OpenCV's V4L2 backend cannot open {self.path}")
        self._capture = capture
        wanted = self.requested
        if wanted["format"]:
            capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*wanted["format"]))
        for size, prop in (
            (wanted["width"], cv2.CAP_PROP_FRAME_WIDTH),
            (wanted["height"], cv2.CAP_PROP_FRAME_HEIGHT),
        ):
            if size:
                capture.set(prop, size)
        if wanted["fps"]:
            capture.set(cv2.CAP_PROP_FPS, wanted["fps"])
        fourcc = int(capture.get(cv2.CAP_PROP_FOURCC))
        self.applied = CaptureSettings(
            width=int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            height=int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            fps=float(capture.get(cv2.CAP_PROP_FPS)),
            format="".join(chr((fourcc >> 8 * i) & 0xFF) for i in range(4)) if fourcc else "",
        )
        applied: dict[str, object] = dict(self.applied)
        for key, value in wanted.items():
            if value and value != applied[key]:
                self._warn(f"{self.path}: asked for {key} {value}, the device applied {applied[key]}")
        if self._controls_factory is not None:
            self._open_controls(self._controls_factory)
        if self._exposure_s is not None:  # a reopen keeps the exposure it had
            self.set_exposure(self._exposure_s)

    def _open_controls(self, factory: Callable[[str], V4L2Controls]) -> None:
        """The exposure's real range, and a frame rate that long exposures may not stretch."""
        self._controls = controls = factory(self.path)
        exposure = controls.query(EXPOSURE_ABSOLUTE)
        if exposure is not None:
            self.exposure_range_units = (exposure.minimum, exposure.maximum)
        if controls.query(EXPOSURE_AUTO_PRIORITY) is not None and not controls.set(EXPOSURE_AUTO_PRIORITY, 0):
            self._warn(f"{self.path} keeps a dynamic frame rate: long exposures may lengthen the latency")

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        print(f"warning: {message}", file=sys.stderr)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
        if self._controls is not None:
            self._controls.close()
            self._controls = None

    # Exposure ------------------------------------------------------------------------

    def default_exposures(self) -> tuple[float, ...]:
        """Five exposures two stops apart, up to the frame interval (1/30 s at most)."""
        longest = min(1 / 30, 1 / self.applied["fps"]) if self.applied.get("fps") else 1 / 30
        return tuple(longest / 4.0**k for k in reversed(range(5)))

    def set_exposure(self, seconds: float) -> float:
        if not (math.isfinite(seconds) and seconds > 0):
            raise StationError(f"exposure time {seconds!r} s must be positive and finite")
        capture = self._require()
        units = max(1, round(seconds / EXPOSURE_UNIT_S))
        if self.exposure_range_units is not None:
            low, high = self.exposure_range_units
            if not low <= units <= high:
                clamped = min(max(units, low), high)
                self._warn(
                    f"{self.path}: exposure {seconds:.6g} s is outside its range {low * EXPOSURE_UNIT_S:.6g}–"
                    f"{high * EXPOSURE_UNIT_S:.6g} s; using {clamped * EXPOSURE_UNIT_S:.6g} s"
                )
                units = clamped
        before_s = self._exposure_s or float(capture.get(cv2.CAP_PROP_EXPOSURE)) * EXPOSURE_UNIT_S
        if self._last_level is None:  # the first change: one frame of the old exposure to compare with
            self._last_level = _middle_level(self.grab())
        if capture.get(cv2.CAP_PROP_AUTO_EXPOSURE) != MANUAL:
            capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, MANUAL)
        if not capture.set(cv2.CAP_PROP_EXPOSURE, units):  # EACCES: auto-exposure came back on
            capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, MANUAL)
            if not capture.set(cv2.CAP_PROP_EXPOSURE, units):
                raise StationError(f"{self.path} refuses manual exposure (it stays in auto-exposure)")
        applied = float(capture.get(cv2.CAP_PROP_EXPOSURE)) * EXPOSURE_UNIT_S
        if applied < units * EXPOSURE_UNIT_S * (1 - 1e-6):
            interval = 1 / self.applied["fps"] if self.applied.get("fps") else float("nan")
            self._warn(
                f"{self.path} clamped exposure {seconds:.6g} s to {applied:.6g} s "
                f"(the frame interval is {interval:.6g} s)"
            )
        self._exposure_s = applied
        self._pending_step = applied / before_s if before_s > 0 else None
        return applied

    def _require(self) -> Capture:
        if self._capture is None:
            raise CameraDisconnected(f"{self.path} is closed")
        return self._capture

    # Frames --------------------------------------------------------------------------

    def grab(self) -> Frame:
        capture = self._require()
        ok, image = capture.read()
        if not ok or image is None:
            raise CameraDisconnected(f"{self.path} stopped delivering frames (unplugged or timed out)")
        self._sequence += 1
        pixels = np.ascontiguousarray(image[..., ::-1])
        exposure_s = self._exposure_s or float(capture.get(cv2.CAP_PROP_EXPOSURE)) * EXPOSURE_UNIT_S
        return Frame(
            pixels=pixels,
            bit_depth=8 if pixels.dtype == np.uint8 else 16,
            exposure_s=exposure_s if exposure_s > 0 else 1 / 30,
            gain=1.0,
            timestamp_s=time.monotonic(),
            sequence=self._sequence,
            source_id=self.source_id,
        )

    def _first_frame_with(self, applied_s: float) -> Frame:
        """After the dropped latency frames: the first frame whose brightness moved with the
        exposure step (the driver labels every frame with the new exposure, so only the
        picture can tell an old one)."""
        step = self._pending_step
        for _ in range(self.max_stale_frames + 1):
            frame = self.grab()
            level = _middle_level(frame)
            if (
                step is None
                or self._last_level is None
                or _moved(self._last_level, level, step, frame.max_code)
            ):
                self._last_level = level
                self._pending_step = None
                return frame
        raise StaleFrameError(
            f"{self.path} still showed the old exposure's brightness {self.max_stale_frames + 1} frames "
            f"after a {step:.3g}× exposure change"
        )


def _middle_level(frame: Frame) -> float:
    """Mean green code of the frame's middle quarter (the static region of a probe set-up)."""
    h, w = frame.pixels.shape[:2]
    return float(frame.pixels[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4, 1].mean())


def _moved(before: float, after: float, step: float, max_code: int) -> bool:
    """Whether the brightness moved at least half the exposure step, or hit the code limits."""
    if abs(math.log(step)) < 0.1:  # no real change to see
        return True
    if after >= 0.98 * max_code or after <= 0.02 * max_code:
        return (after > before) == (step > 1)
    ratio = (after + 1.0) / (before + 1.0)
    return ratio >= step**0.5 if step > 1 else ratio <= step**0.5


def list_v4l2_devices(dev: Path = Path("/dev"), sysfs: Path = SYSFS) -> list[tuple[str, str]]:
    """(URI, name) of every /dev/video* node, named from sysfs where it can be read."""
    found = []
    for node in sorted(dev.glob("video*")):
        try:
            name = (sysfs / node.name / "name").read_text().strip()
        except OSError:
            name = "unknown device"
        found.append((f"v4l2://{node}", name))
    return found
