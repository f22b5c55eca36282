"""UVC exposure control over pyusb class requests, for a webcam that no kernel driver owns
(macOS, Windows with libusb, or a Linux box with uvcvideo unbound).

The camera terminal's controls are addressed by the VideoControl interface and the
terminal's id, read from the interface's class-specific descriptors: auto-exposure mode is
selector 0x02 (one byte: 1 manual, 2 auto, 4 shutter priority, 8 aperture priority) and
the exposure time selector 0x04 (four bytes, little-endian, 100 µs units). Frames come
from OpenCV's capture of the same camera; :class:`UvcCapture` joins the two behind
OpenCV's ``VideoCapture`` interface so :class:`station.drivers.v4l2.V4L2Camera`'s bracket logic
(manual first, read back, latency, brightness check) serves both.

On Linux, where uvcvideo owns the interface, the control requests would fight the kernel:
the camera is refused with the ``v4l2://`` URI to use instead.
"""

from __future__ import annotations

import struct

import cv2
import usb.core

from station.core.errors import CameraDisconnected, StationError
from station.drivers.usb_devices import VIDEO, describe_usb_error

__all__ = ["UvcCapture", "UvcExposureControl"]

SET_CUR, GET_CUR = 0x01, 0x81
OUT, IN = 0x21, 0xA1  # class request to an interface
AE_MODE, EXPOSURE_TIME_ABSOLUTE = 0x02, 0x04
MANUAL_MODE = 0x01
CS_INTERFACE, VC_INPUT_TERMINAL, CAMERA_TERMINAL = 0x24, 0x02, 0x0201


class UvcExposureControl:
    """Exposure of one UVC camera's camera terminal."""

    def __init__(self, device: usb.core.Device) -> None:
        self.device = device
        self.name = f"{device.idVendor:04x}:{device.idProduct:04x}"
        control = next(
            (i for c in device for i in c if i.bInterfaceClass == VIDEO and i.bInterfaceSubClass == 0x01),
            None,
        )
        if control is None:
            raise StationError(f"USB device {self.name} has no UVC VideoControl interface")
        self.interface = control.bInterfaceNumber
        try:
            owned = device.is_kernel_driver_active(self.interface)
        except (NotImplementedError, usb.core.USBError):
            owned = False
        if owned:
            raise StationError(
                f"USB camera {self.name} is bound to the uvcvideo kernel driver; use its v4l2:///dev/videoN "
                "URI (`station devices` lists it) rather than usb://"
            )
        terminal = _camera_terminal(bytes(control.extra_descriptors))
        if terminal is None:
            raise StationError(f"USB camera {self.name} describes no camera terminal")
        self.terminal: int = terminal

    def _request(self, request_type: int, request: int, selector: int, data) -> bytes:
        try:
            result = self.device.ctrl_transfer(
                request_type,
                request,
                selector << 8,
                (self.terminal << 8) | self.interface,
                data,
                timeout=1000,
            )
        except usb.core.USBError as error:
            raise CameraDisconnected(describe_usb_error(self.name, error)) from None
        return bytes(result) if request_type == IN else b""

    def set_manual(self) -> None:
        self._request(OUT, SET_CUR, AE_MODE, bytes([MANUAL_MODE]))

    def mode(self) -> int:
        return self._request(IN, GET_CUR, AE_MODE, 1)[0]

    def set_exposure_units(self, units: int) -> None:
        self._request(OUT, SET_CUR, EXPOSURE_TIME_ABSOLUTE, struct.pack("<I", units))

    def exposure_units(self) -> int:
        return struct.unpack("<I", self._request(IN, GET_CUR, EXPOSURE_TIME_ABSOLUTE, 4))[0]


def _camera_terminal(extra: bytes) -> int | None:
    """The camera terminal's id from a VideoControl interface's class-specific descriptors."""
    offset = 0
    while offset + 6 <= len(extra):
        length = extra[offset]
        if length == 0:
            return None
        kind, subtype = extra[offset + 1], extra[offset + 2]
        terminal_type = struct.unpack_from("<H", extra, offset + 4)[0]
        if kind == CS_INTERFACE and subtype == VC_INPUT_TERMINAL and terminal_type == CAMERA_TERMINAL:
            return extra[offset + 3]
        offset += length
    return None


class UvcCapture:
    """OpenCV's ``VideoCapture`` interface: frames from ``frames``, exposure and its mode from
    the UVC control (V4L2's codes: auto-exposure 1 = manual, exposure in 100 µs)."""

    def __init__(self, frames, control: UvcExposureControl) -> None:
        self.frames = frames
        self.control = control

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self.frames.isOpened()

    def get(self, prop: int) -> float:
        if prop == cv2.CAP_PROP_AUTO_EXPOSURE:
            return 1.0 if self.control.mode() == MANUAL_MODE else 3.0
        if prop == cv2.CAP_PROP_EXPOSURE:
            return float(self.control.exposure_units())
        return self.frames.get(prop)

    def set(self, prop: int, value: float) -> bool:
        if prop == cv2.CAP_PROP_AUTO_EXPOSURE:
            if value == 1:
                self.control.set_manual()
            return True
        if prop == cv2.CAP_PROP_EXPOSURE:
            if self.control.mode() != MANUAL_MODE:
                return False  # what V4L2 answers with EACCES
            self.control.set_exposure_units(int(value))
            return True
        return self.frames.set(prop, value)

    def read(self):
        return self.frames.read()

    def release(self) -> None:
        self.frames.release()
