"""USB cameras through pyusb: finding one by ``VID:PID``, listing the camera classes, and the
one-sentence errors for a device that is missing, busy or not permitted.

Two USB classes are cameras to the station: video (UVC, class 0x0E; exposure through class
control requests, :mod:`station.drivers.uvc`) and still image (PTP, class 0x06; DSLRs and
mirrorless cameras, :mod:`station.drivers.ptp`). Every function takes an optional pyusb
``backend``: the tests pass a fake one (``usb.backend.IBackend``) that plays the device
side, so the real pyusb calls run.
"""

from __future__ import annotations

import errno

import usb.core
import usb.util

from station.core.errors import StationError

__all__ = [
    "STILL_IMAGE",
    "VIDEO",
    "describe_usb_error",
    "find_usb_device",
    "list_usb_cameras",
    "parse_vid_pid",
]

VIDEO = 0x0E
STILL_IMAGE = 0x06
default_backend = None
"""The pyusb backend used when none is passed: None lets pyusb pick libusb. The one patch
point for tests, which put their fake backend here so that ``usb://`` URIs reach it."""


def parse_vid_pid(text: str) -> tuple[int, int]:
    """``046d:0825`` → (0x046D, 0x0825)."""
    vid, sep, pid = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(vid, 16), int(pid, 16)
    except ValueError:
        raise StationError(
            f"usb://{text} is not usb://VID:PID with hexadecimal ids, as in usb://046d:0825"
        ) from None


def describe_usb_error(name: str, error: usb.core.USBError) -> str:
    """One sentence with the fix for a USB error on device ``name``."""
    if error.errno == errno.EACCES:
        return (
            f"permission denied on USB device {name}: add a udev rule that gives your user access "
            f'(SUBSYSTEM=="usb", ATTR{{idVendor}}=="{name[:4]}", MODE="0666") or run as root'
        )
    if error.errno == errno.EBUSY:
        return (
            f"USB device {name} is busy: another process or a kernel driver holds it "
            "(gphoto2, gvfs-gphoto2-volume-monitor, uvcvideo); stop it and try again"
        )
    if error.errno in (errno.ENODEV, errno.ENOENT, errno.EPIPE):
        return f"USB device {name} went away (unplugged)"
    return f"USB device {name} failed: {error.strerror or error}"


def find_usb_device(vid: int, pid: int, backend=None) -> usb.core.Device:
    try:
        device = usb.core.find(idVendor=vid, idProduct=pid, backend=backend or default_backend)
    except usb.core.NoBackendError:
        raise StationError("pyusb finds no USB backend here; install libusb-1.0") from None
    if device is None:
        raise StationError(
            f"no USB device {vid:04x}:{pid:04x} is connected; `station devices` lists the cameras"
        )
    return device


def camera_class(device: usb.core.Device) -> int | None:
    """VIDEO or STILL_IMAGE when the device has an interface of that class, else None."""
    for configuration in device:
        for interface in configuration:
            if interface.bInterfaceClass in (VIDEO, STILL_IMAGE):
                return interface.bInterfaceClass
    return None


def list_usb_cameras(backend=None) -> list[tuple[str, str]]:
    """(URI, what it is) for every connected USB device of the video or still-image class."""
    try:
        devices = list(usb.core.find(find_all=True, backend=backend or default_backend))
    except usb.core.NoBackendError:
        raise StationError("pyusb finds no USB backend here; install libusb-1.0") from None
    found = []
    for device in devices:
        kind = camera_class(device)
        if kind is None:
            continue
        label = "UVC video" if kind == VIDEO else "PTP still camera"
        found.append((f"usb://{device.idVendor:04x}:{device.idProduct:04x}", label))
    return found
