"""``usb://VID:PID`` for a still camera (DSLR, mirrorless) over PTP: the high-quality probe.

One frame is one shot: set the exposure-time property, initiate a capture, wait for the
camera's ObjectAdded event, fetch the new object, delete it from the card, and decode it
with rawpy into linear 16-bit RGB (:func:`station.drivers.files.read_raw`). A bracket is a sequence
of those; the camera applies each setting to the next shot, so there is no latency to
drop, and the exposure is read back from the camera (it rounds to its own steps).

PTP over USB (ISO 15740) sends containers on the bulk endpoints: length (u32), type (u16:
1 command, 2 data, 3 response, 4 event), code (u16), transaction id (u32), then parameters
or data; events arrive on the interrupt endpoint.
"""

from __future__ import annotations

import contextlib
import struct
import tempfile
import time
from pathlib import Path

import numpy as np
import usb.core
import usb.util

from station.core.errors import CameraDisconnected, StationError
from station.core.frames import Frame
from station.drivers.camera import DeviceCamera
from station.drivers.files import read_raw
from station.drivers.usb_devices import STILL_IMAGE, describe_usb_error, find_usb_device

__all__ = ["PtpCamera"]

COMMAND, DATA, RESPONSE, EVENT = 1, 2, 3, 4
OPEN_SESSION, CLOSE_SESSION = 0x1002, 0x1003
INITIATE_CAPTURE, GET_OBJECT, DELETE_OBJECT = 0x100E, 0x1009, 0x100B
GET_DEVICE_PROP_VALUE, SET_DEVICE_PROP_VALUE = 0x1015, 0x1016
EXPOSURE_TIME = 0x500D
"""The exposure-time property: a u32 in units of 0.1 ms."""
OBJECT_ADDED = 0x4002
OK = 0x2001
SESSION_ALREADY_OPEN = 0x201E
HEADER = struct.Struct("<IHHI")
UNIT_S = 1e-4


class PtpCamera(DeviceCamera):
    """A PTP still camera; see the module docstring."""

    live = True
    exposure_latency = 0

    def __init__(self, vid: int, pid: int, *, timeout_s: float = 10.0, backend=None) -> None:
        self.name = f"{vid:04x}:{pid:04x}"
        self.source_id = f"usb:{self.name}"
        self.ids = (vid, pid)
        self.timeout_ms = int(timeout_s * 1000)
        self.backend = backend
        self._transaction = 0
        self._exposure_s: float | None = None
        self._sequence = 0
        self._open()

    # The link --------------------------------------------------------------------------

    def _open(self) -> None:
        device = find_usb_device(*self.ids, backend=self.backend)
        interface = next((i for c in device for i in c if i.bInterfaceClass == STILL_IMAGE), None)
        if interface is None:
            raise StationError(f"USB device {self.name} is not a PTP still camera")

        def endpoint(direction: int, kind: int):
            return usb.util.find_descriptor(
                interface,
                custom_match=lambda e: (
                    usb.util.endpoint_direction(e.bEndpointAddress) == direction
                    and usb.util.endpoint_type(e.bmAttributes) == kind
                ),
            )

        self._out = endpoint(usb.util.ENDPOINT_OUT, usb.util.ENDPOINT_TYPE_BULK)
        self._in = endpoint(usb.util.ENDPOINT_IN, usb.util.ENDPOINT_TYPE_BULK)
        self._events = endpoint(usb.util.ENDPOINT_IN, usb.util.ENDPOINT_TYPE_INTR)
        if self._out is None or self._in is None or self._events is None:
            raise StationError(f"PTP camera {self.name} lacks its bulk or interrupt endpoints")
        self.device = device
        try:
            code, _ = self._transact(OPEN_SESSION, 1)
        except CameraDisconnected as error:  # at open, say what to do rather than "reconnecting"
            raise StationError(str(error)) from None
        if code not in (OK, SESSION_ALREADY_OPEN):
            raise StationError(f"PTP camera {self.name} refused a session (response 0x{code:04x})")
        if self._exposure_s is not None:
            self.set_exposure(self._exposure_s)

    def close(self) -> None:
        if getattr(self, "device", None) is None:
            return
        with contextlib.suppress(CameraDisconnected):  # an unplugged camera has no session to close
            self._transact(CLOSE_SESSION)
        usb.util.dispose_resources(self.device)
        self.device = None

    def _transact(self, code: int, *params: int, data: bytes | None = None) -> tuple[int, bytes]:
        """One operation: command, optional data out, then the data in (if any) and the response."""
        if getattr(self, "device", None) is None:
            raise CameraDisconnected(f"PTP camera {self.name} is closed")
        self._transaction += 1
        tid = self._transaction
        payload = struct.pack(f"<{len(params)}I", *params)
        try:
            self._out.write(
                HEADER.pack(HEADER.size + len(payload), COMMAND, code, tid) + payload, self.timeout_ms
            )
            if data is not None:
                self._out.write(HEADER.pack(HEADER.size + len(data), DATA, code, tid) + data, self.timeout_ms)
            received = b""
            while True:
                kind, body = self._read_container()
                if kind == DATA:
                    received = body
                elif kind == RESPONSE:
                    return struct.unpack_from("<H", self._last_header, 6)[0], received
        except usb.core.USBError as error:
            raise CameraDisconnected(describe_usb_error(self.name, error)) from None

    def _read_container(self) -> tuple[int, bytes]:
        chunk = bytes(self._in.read(max(self._in.wMaxPacketSize, 512), self.timeout_ms))
        length, kind = struct.unpack_from("<IH", chunk, 0)
        while len(chunk) < length:
            chunk += bytes(self._in.read(min(length - len(chunk), 1 << 20), self.timeout_ms))
        self._last_header = chunk[: HEADER.size]
        return kind, chunk[HEADER.size : length]

    def _wait_for_event(self, code: int) -> tuple[int, ...]:
        deadline = time.monotonic() + self.timeout_ms / 1000
        while time.monotonic() < deadline:
            try:
                packet = bytes(self._events.read(64, 500))
            except usb.core.USBTimeoutError:
                continue
            except usb.core.USBError as error:
                raise CameraDisconnected(describe_usb_error(self.name, error)) from None
            length, kind, event = struct.unpack_from("<IHH", packet, 0)
            if kind == EVENT and event == code:
                count = (length - HEADER.size) // 4
                return struct.unpack_from(f"<{count}I", packet, HEADER.size)
        raise CameraDisconnected(
            f"PTP camera {self.name} announced no new picture in {self.timeout_ms / 1000:.0f} s"
        )

    # Exposure and shots ----------------------------------------------------------------

    def default_exposures(self) -> tuple[float, ...]:
        """Five shots two stops apart, 1/4000 s to 1/15 s."""
        return (1 / 4000, 1 / 1000, 1 / 250, 1 / 60, 1 / 15)

    def set_exposure(self, seconds: float) -> float:
        if not (np.isfinite(seconds) and seconds > 0):
            raise StationError(f"exposure time {seconds!r} s must be positive and finite")
        units = max(1, round(seconds / UNIT_S))
        code, _ = self._transact(SET_DEVICE_PROP_VALUE, EXPOSURE_TIME, data=struct.pack("<I", units))
        if code != OK:
            raise StationError(
                f"PTP camera {self.name} refused exposure {seconds:.6g} s (response 0x{code:04x})"
            )
        code, value = self._transact(GET_DEVICE_PROP_VALUE, EXPOSURE_TIME)
        self._exposure_s = (
            struct.unpack("<I", value)[0] * UNIT_S if code == OK and len(value) == 4 else units * UNIT_S
        )
        return self._exposure_s

    def grab(self) -> Frame:
        """One shot at the current exposure, decoded linearly."""
        code, _ = self._transact(INITIATE_CAPTURE, 0, 0)
        if code != OK:
            raise StationError(f"PTP camera {self.name} refused to capture (response 0x{code:04x})")
        (handle, *_) = self._wait_for_event(OBJECT_ADDED)
        code, picture = self._transact(GET_OBJECT, handle)
        if code != OK or not picture:
            raise CameraDisconnected(f"PTP camera {self.name} did not hand over picture {handle}")
        self._transact(DELETE_OBJECT, handle)  # the card must not fill up during a session
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "shot.dng"
            path.write_bytes(picture)
            pixels = read_raw(path)
        self._sequence += 1
        return Frame(
            pixels=pixels,
            bit_depth=16,
            exposure_s=self._exposure_s or 1 / 60,
            gain=1.0,
            timestamp_s=time.monotonic(),
            sequence=self._sequence,
            source_id=self.source_id,
        )
