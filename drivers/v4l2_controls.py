"""V4L2 controls that OpenCV does not expose, through three ioctls on the device node:
VIDIOC_QUERYCTRL (a control's range and default), VIDIOC_G_CTRL and VIDIOC_S_CTRL.

The camera driver uses them for what OpenCV hides:

- the exposure time's real range (``exposure_time_absolute`` min and max), so a bracket is
  clamped before it is written rather than silently by the device;
- ``exposure_dynamic_framerate`` (``V4L2_CID_EXPOSURE_AUTO_PRIORITY``), set to 0 so a long
  exposure cannot stretch the frame interval, which would change the latency in seconds
  and the frame rate under the loop.

:data:`IOCTL` is the one patch point: tests replace it with a fake device's answers.
"""

from __future__ import annotations

import errno
import fcntl
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass

from station.core.errors import StationError

__all__ = [
    "EXPOSURE_ABSOLUTE",
    "EXPOSURE_AUTO",
    "EXPOSURE_AUTO_PRIORITY",
    "IOCTL",
    "ControlRange",
    "V4L2Controls",
]

CAMERA_CLASS_BASE = 0x009A0900
EXPOSURE_AUTO = CAMERA_CLASS_BASE + 1
EXPOSURE_ABSOLUTE = CAMERA_CLASS_BASE + 2
EXPOSURE_AUTO_PRIORITY = CAMERA_CLASS_BASE + 3
QUERYCTRL = struct.Struct("<II32siiiiI8x")  # struct v4l2_queryctrl, 68 bytes
CONTROL = struct.Struct("<Ii")  # struct v4l2_control
FLAG_DISABLED = 0x0001


def _iowr(number: int, size: int) -> int:
    """The _IOWR('V', number, size) request code of linux/videodev2.h."""
    return (3 << 30) | (size << 16) | (ord("V") << 8) | number


VIDIOC_QUERYCTRL = _iowr(36, QUERYCTRL.size)
VIDIOC_G_CTRL = _iowr(27, CONTROL.size)
VIDIOC_S_CTRL = _iowr(28, CONTROL.size)

IOCTL: Callable[[int, int, bytearray], int] = fcntl.ioctl
"""``ioctl(fd, request, buffer)`` that fills ``buffer`` in place; the patch point for tests."""


@dataclass(frozen=True)
class ControlRange:
    name: str
    minimum: int
    maximum: int
    step: int
    default: int


class V4L2Controls:
    """The controls of one open V4L2 node."""

    def __init__(self, path: str) -> None:
        self.path = path
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_NONBLOCK)
        except OSError as error:
            raise StationError(f"cannot open {path} for its controls: {error.strerror}") from None

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def query(self, control: int) -> ControlRange | None:
        """The control's range, or None when the device has no such control (or it is disabled)."""
        buffer = bytearray(QUERYCTRL.pack(control, 0, b"", 0, 0, 0, 0, 0))
        try:
            IOCTL(self.fd, VIDIOC_QUERYCTRL, buffer)
        except OSError as error:
            if error.errno == errno.EINVAL:
                return None
            raise StationError(f"{self.path}: VIDIOC_QUERYCTRL failed: {error.strerror}") from None
        _, _, name, minimum, maximum, step, default, flags = QUERYCTRL.unpack(buffer)
        if flags & FLAG_DISABLED:
            return None
        return ControlRange(name.rstrip(b"\0").decode("ascii", "replace"), minimum, maximum, step, default)

    def get(self, control: int) -> int:
        buffer = bytearray(CONTROL.pack(control, 0))
        try:
            IOCTL(self.fd, VIDIOC_G_CTRL, buffer)
        except OSError as error:
            raise StationError(
                f"{self.path}: reading control 0x{control:08x} failed: {error.strerror}"
            ) from None
        return CONTROL.unpack(buffer)[1]

    def set(self, control: int, value: int) -> bool:
        """Write a control; False when the device refuses it now (EACCES: e.g. exposure while
        auto-exposure is on, or a read-only control)."""
        buffer = bytearray(CONTROL.pack(control, int(value)))
        try:
            IOCTL(self.fd, VIDIOC_S_CTRL, buffer)
        except OSError as error:
            if error.errno == errno.EACCES:
                return False
            raise StationError(
                f"{self.path}: writing control 0x{control:08x} failed: {error.strerror}"
            ) from None
        return True
