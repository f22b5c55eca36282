"""A fake pyusb backend (``usb.backend.IBackend``) that plays the device side of two cameras,
so the station's real pyusb calls (descriptors, control, bulk and interrupt transfers) run:

- :class:`FakeUvcCamera`: a webcam's VideoControl interface with a camera terminal, whose
  auto-exposure mode and exposure time answer UVC class requests;
- :class:`FakePtpCamera`: a still camera speaking PTP on bulk and interrupt endpoints; each
  shot is a DNG (pidng) of a fixed scene at the exposure set, rounded to 1/3-stop steps.
"""

from __future__ import annotations

import errno
import struct
import tempfile
from collections import deque
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import usb.backend
import usb.core

from tests.drivers.dng import BLACK, WHITE, write_dng

DEVICE_FIELDS = dict(
    bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceSubClass=0, bDeviceProtocol=0, bMaxPacketSize0=64,
    bcdDevice=0x0100, iManufacturer=0, iProduct=0, iSerialNumber=0, bNumConfigurations=1,
    bus=1, port_number=1, port_numbers=(1,), speed=3,
)  # fmt: skip


def _endpoint(address: int, attributes: int, size: int = 512) -> SimpleNamespace:
    return SimpleNamespace(
        bLength=7, bDescriptorType=5, bEndpointAddress=address, bmAttributes=attributes,
        wMaxPacketSize=size, bInterval=0, bRefresh=0, bSynchAddress=0, extra_descriptors=[],
    )  # fmt: skip


def _interface(number: int, cls: int, subclass: int, protocol: int, endpoints, extra=b"") -> SimpleNamespace:
    return SimpleNamespace(
        bLength=9, bDescriptorType=4, bInterfaceNumber=number, bAlternateSetting=0,
        bNumEndpoints=len(endpoints), bInterfaceClass=cls, bInterfaceSubClass=subclass,
        bInterfaceProtocol=protocol, iInterface=0, extra_descriptors=list(extra), endpoints=endpoints,
    )  # fmt: skip


def _timeout() -> usb.core.USBTimeoutError:
    return usb.core.USBTimeoutError("Operation timed out", -7, errno.ETIMEDOUT)


class FakeUsbDevice:
    def __init__(self, vid: int, pid: int, address: int, interfaces) -> None:
        self.descriptor = SimpleNamespace(
            idVendor=vid, idProduct=pid, address=address, bDeviceClass=0, **DEVICE_FIELDS
        )
        self.configuration = SimpleNamespace(
            bLength=9, bDescriptorType=2, wTotalLength=0, bNumInterfaces=len(interfaces),
            bConfigurationValue=1, iConfiguration=0, bmAttributes=0x80, bMaxPower=250, extra_descriptors=[],
        )  # fmt: skip
        self.interfaces = interfaces
        self.open_error: int | None = None
        self.unplugged = False

    def check(self) -> None:
        if self.unplugged:
            raise usb.core.USBError("No such device", -4, errno.ENODEV)


class FakeUvcCamera(FakeUsbDevice):
    """A webcam: VideoControl (camera terminal id 1) and VideoStreaming interfaces."""

    def __init__(self, vid: int = 0x046D, pid: int = 0x0825, *, kernel_driver: bool = False) -> None:
        header = bytes([13, 0x24, 0x01, 0x00, 0x01, 0x33, 0x00, 0x80, 0x8D, 0x5B, 0x00, 0x01, 0x01])
        terminal = bytes([18, 0x24, 0x02, 0x01, 0x01, 0x02, 0x00, 0x00, 0, 0, 0, 0, 0, 0, 0, 3, 0x0A, 0x00])
        super().__init__(
            vid,
            pid,
            2,
            [
                _interface(0, 0x0E, 0x01, 0x00, [_endpoint(0x87, 0x03, 16)], header + terminal),
                _interface(1, 0x0E, 0x02, 0x00, [_endpoint(0x81, 0x02)]),
            ],
        )
        self.kernel_driver = kernel_driver
        self.ae_mode = 0x08  # aperture priority: auto
        self.exposure_units = 156
        self.limits = (3, 2047)
        self.requests: list[tuple[int, int, int, int]] = []

    def control(self, request_type: int, request: int, value: int, index: int, data) -> bytes | int:
        self.check()
        self.requests.append((request_type, request, value, index))
        selector, terminal, interface = value >> 8, index >> 8, index & 0xFF
        if (terminal, interface) != (1, 0):
            raise usb.core.USBError("Pipe error", -9, errno.EPIPE)
        if request == 0x01:  # SET_CUR
            payload = bytes(data)
            if selector == 0x02:
                self.ae_mode = payload[0]
            elif selector == 0x04:
                if self.ae_mode != 0x01:  # the camera stalls the request while in auto
                    raise usb.core.USBError("Pipe error", -9, errno.EPIPE)
                self.exposure_units = int(np.clip(struct.unpack("<I", payload)[0], *self.limits))
            return len(payload)
        if request == 0x81:  # GET_CUR
            return bytes([self.ae_mode]) if selector == 0x02 else struct.pack("<I", self.exposure_units)
        raise usb.core.USBError("Pipe error", -9, errno.EPIPE)


THIRD_STOPS = np.array([2.0 ** (k / 3) for k in range(-45, 10)])  # 1/32768 s … 8 s, in seconds


class FakePtpCamera(FakeUsbDevice):
    """A still camera on PTP: bulk out 0x01, bulk in 0x82, interrupt in 0x83."""

    def __init__(self, vid: int = 0x04A9, pid: int = 0x3294) -> None:
        endpoints = [_endpoint(0x01, 0x02), _endpoint(0x82, 0x02), _endpoint(0x83, 0x03, 64)]
        super().__init__(vid, pid, 3, [_interface(0, 0x06, 0x01, 0x01, endpoints)])
        rng = np.random.default_rng(4)
        blocks = rng.uniform(0.05, 1.0, (8, 8))
        self.radiance = np.kron(blocks, np.ones((8, 8)))
        self.exposure_units = 100
        self.session = False
        self.objects: dict[int, bytes] = {}
        self.bulk_in: deque[bytes] = deque()
        self.events: deque[bytes] = deque()
        self._pending_data: tuple[int, int, int] | None = None
        self.operations: list[int] = []
        self._next_handle = 0x1000

    def _respond(self, code: int, tid: int, data: bytes | None = None, op: int = 0) -> None:
        if data is not None:
            self.bulk_in.append(struct.pack("<IHHI", 12 + len(data), 2, op, tid) + data)
        self.bulk_in.append(struct.pack("<IHHI", 12, 3, code, tid))

    def bulk_write(self, data: bytes) -> int:
        self.check()
        length, kind, code, tid = struct.unpack_from("<IHHI", data, 0)
        params = struct.unpack_from(f"<{(length - 12) // 4}I", data, 12) if kind == 1 else ()
        if kind == 2:  # the data phase of SetDevicePropValue
            _, prop, _ = self._pending_data
            self._pending_data = None
            if prop == 0x500D:
                seconds = struct.unpack_from("<I", data, 12)[0] * 1e-4
                nearest = THIRD_STOPS[np.argmin(np.abs(np.log(THIRD_STOPS / seconds)))]
                self.exposure_units = max(1, round(nearest / 1e-4))
            self._respond(0x2001, tid)
            return len(data)
        self.operations.append(code)
        if code == 0x1002:
            self.session = True
            self._respond(0x2001, tid)
        elif not self.session:
            self._respond(0x2003, tid)  # session not open
        elif code == 0x1003:
            self.session = False
            self._respond(0x2001, tid)
        elif code == 0x1016:
            self._pending_data = (tid, params[0], code)
        elif code == 0x1015:
            self._respond(0x2001, tid, struct.pack("<I", self.exposure_units), op=code)
        elif code == 0x100E:
            handle = self._next_handle = self._next_handle + 1
            self.objects[handle] = self._shot()
            self._respond(0x2001, tid)
            self.events.append(struct.pack("<IHHII", 16, 4, 0x4002, tid, handle))
        elif code == 0x1009:
            self._respond(0x2001, tid, self.objects[params[0]], op=code)
        elif code == 0x100B:
            del self.objects[params[0]]
            self._respond(0x2001, tid)
        else:
            self._respond(0x2005, tid)  # operation not supported
        return len(data)

    def _shot(self) -> bytes:
        seconds = self.exposure_units * 1e-4
        signal = self.radiance * seconds * 12 * (WHITE - BLACK)  # 1/15 s stays under white
        mosaic = np.clip(np.rint(BLACK + signal), 0, WHITE).astype(np.uint16)
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "shot.dng"
            write_dng(path, mosaic, seconds)
            return path.read_bytes()

    def bulk_read(self, size: int) -> bytes:
        self.check()
        if not self.bulk_in:
            raise _timeout()
        head = self.bulk_in[0]
        if len(head) <= size:
            return self.bulk_in.popleft()
        self.bulk_in[0] = head[size:]
        return head[:size]

    def interrupt_read(self, size: int) -> bytes:
        self.check()
        if not self.events:
            raise _timeout()
        return self.events.popleft()


class FakeBackend(usb.backend.IBackend):
    """The host side pyusb talks to; each handle is the device itself."""

    def __init__(self, *devices: FakeUsbDevice) -> None:
        self.devices = list(devices)

    def enumerate_devices(self):
        return iter([d for d in self.devices if not d.unplugged])

    def get_device_descriptor(self, dev):
        return dev.descriptor

    def get_configuration_descriptor(self, dev, config):
        return dev.configuration

    def get_interface_descriptor(self, dev, intf, alt, config):
        if alt:
            raise IndexError("no alternate settings")  # how pyusb learns there are none
        return dev.interfaces[intf]

    def get_endpoint_descriptor(self, dev, ep, intf, alt, config):
        return dev.interfaces[intf].endpoints[ep]

    def open_device(self, dev):
        if dev.open_error is not None:
            raise usb.core.USBError(
                "Access denied" if dev.open_error == errno.EACCES else "Busy", -3, dev.open_error
            )
        dev.check()
        return dev

    def close_device(self, dev_handle):
        pass

    def set_configuration(self, dev_handle, config_value):
        pass

    def get_configuration(self, dev_handle):
        return 1

    def set_interface_altsetting(self, dev_handle, intf, altsetting):
        pass

    def claim_interface(self, dev_handle, intf):
        dev_handle.check()

    def release_interface(self, dev_handle, intf):
        pass

    def is_kernel_driver_active(self, dev_handle, intf):
        return bool(getattr(dev_handle, "kernel_driver", False))

    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        result = dev_handle.control(bmRequestType, bRequest, wValue, wIndex, data)
        if isinstance(result, bytes):
            data[: len(result)] = type(data)(data.typecode, result)
            return len(result)
        return result

    def bulk_write(self, dev_handle, ep, intf, data, timeout):
        return dev_handle.bulk_write(bytes(data))

    def bulk_read(self, dev_handle, ep, intf, buff, timeout):
        chunk = dev_handle.bulk_read(len(buff))
        buff[: len(chunk)] = type(buff)(buff.typecode, chunk)
        return len(chunk)

    def intr_read(self, dev_handle, ep, intf, buff, timeout):
        chunk = dev_handle.interrupt_read(len(buff))
        buff[: len(chunk)] = type(buff)(buff.typecode, chunk)
        return len(chunk)
