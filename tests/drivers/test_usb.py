"""USB cameras through a fake pyusb backend: the real pyusb control, bulk and interrupt paths
run against a UVC webcam's and a PTP still camera's device side, and rawpy decodes the DNGs
the fake camera shoots."""

from __future__ import annotations

import errno

import cv2
import numpy as np
import pytest

from station.core.errors import CameraDisconnected, StationError
from station.drivers import usb_devices
from station.drivers.ptp import PtpCamera
from station.drivers.sources import open_camera
from station.drivers.usb_devices import list_usb_cameras
from station.drivers.uvc import UvcCapture, UvcExposureControl
from station.drivers.v4l2 import V4L2Camera
from tests.drivers.fake_usb import FakeBackend, FakePtpCamera, FakeUvcCamera

pytest.importorskip("pidng.core", reason="pidng (a test dependency) writes the fake camera's DNGs")


@pytest.fixture
def cameras(monkeypatch):
    uvc, ptp = FakeUvcCamera(), FakePtpCamera()
    backend = FakeBackend(uvc, ptp)
    monkeypatch.setattr(usb_devices, "default_backend", backend)
    return uvc, ptp


def test_usb_cameras_are_listed_by_class_with_their_uris(cameras):
    assert list_usb_cameras() == [("usb://046d:0825", "UVC video"), ("usb://04a9:3294", "PTP still camera")]


def test_a_missing_busy_or_forbidden_device_is_one_sentence(cameras):
    _, ptp = cameras
    with pytest.raises(StationError, match="no USB device 1234:5678 is connected"):
        open_camera("usb://1234:5678")
    with pytest.raises(StationError, match="is not usb://VID:PID"):
        open_camera("usb://webcam")
    ptp.open_error = errno.EACCES
    with pytest.raises(StationError, match="udev rule"):
        open_camera("usb://04a9:3294")
    ptp.open_error = errno.EBUSY
    with pytest.raises(StationError, match="busy: another process or a kernel driver holds it"):
        open_camera("usb://04a9:3294")


def test_uvc_exposure_goes_manual_and_reads_back_through_class_requests(cameras):
    uvc, _ = cameras
    control = UvcExposureControl(usb_devices.find_usb_device(0x046D, 0x0825))
    assert control.terminal == 1 and control.interface == 0
    control.set_manual()
    control.set_exposure_units(40)
    assert control.mode() == 0x01 and control.exposure_units() == 40
    control.set_exposure_units(99999)  # beyond the camera's maximum: it clamps
    assert control.exposure_units() == 2047
    # SET_CUR exposure time: class request to the interface, selector 4, terminal 1 on interface 0.
    assert (0x21, 0x01, 0x04 << 8, 0x0100) in uvc.requests


def test_uvc_bound_to_uvcvideo_points_to_its_v4l2_uri(cameras):
    uvc, _ = cameras
    uvc.kernel_driver = True
    with pytest.raises(StationError, match="bound to the uvcvideo kernel driver; use its v4l2:///dev/videoN"):
        open_camera("usb://046d:0825")


class _Frames:
    """OpenCV's side of the UVC webcam: pictures whose brightness follows the fake's exposure."""

    def __init__(self, uvc: FakeUvcCamera) -> None:
        self.uvc = uvc

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return True

    def get(self, prop):
        return {cv2.CAP_PROP_FRAME_WIDTH: 32.0, cv2.CAP_PROP_FRAME_HEIGHT: 24.0, cv2.CAP_PROP_FPS: 30.0}.get(
            prop, 0.0
        )

    def set(self, prop, value):
        return True

    def read(self):
        level = min(255, self.uvc.exposure_units * 2)
        return True, np.full((24, 32, 3), level, np.uint8)

    def release(self):
        pass


def test_a_uvc_webcam_brackets_with_exposure_over_usb(cameras):
    uvc, _ = cameras
    control = UvcExposureControl(usb_devices.find_usb_device(0x046D, 0x0825))
    camera = V4L2Camera(
        "usb:046d:0825", latency=0, capture_factory=lambda _: UvcCapture(_Frames(uvc), control)
    )
    bracket = camera.capture_bracket((0.001, 0.002, 0.004))
    assert bracket.exposures_s == pytest.approx((0.001, 0.002, 0.004))
    assert [int(f.pixels[0, 0, 1]) for f in bracket.frames] == [20, 40, 80]
    assert uvc.ae_mode == 0x01


def test_a_ptp_bracket_is_shot_fetched_deleted_and_decoded_linearly(cameras):
    _, ptp = cameras
    camera = open_camera("usb://04a9:3294")
    assert isinstance(camera, PtpCamera)
    bracket = camera.capture_bracket((1 / 250, 1 / 60, 1 / 15))
    # The camera rounds to its 1/3-stop steps and says so when read back.
    assert bracket.exposures_s == pytest.approx((2**-8, 2 ** (-18 / 3), 2**-4), rel=2e-3)
    assert bracket.bit_depth == 16 and not ptp.objects  # every shot was deleted from the card
    inside = np.zeros(bracket.frames[0].pixels.shape[:2], bool)
    inside[2::8, 2::8] = True  # block interiors, where demosaicing is exact
    per_second = [f.pixels[inside].astype(float) / f.exposure_s for f in bracket.frames]
    np.testing.assert_allclose(per_second[1], per_second[0], rtol=0.01)
    np.testing.assert_allclose(per_second[2], per_second[0], rtol=0.01)
    assert ptp.operations[:1] == [0x1002] and ptp.operations.count(0x100E) == 3
    camera.close()
    assert not ptp.session


def test_unplugging_a_ptp_camera_mid_bracket_is_a_disconnect_that_reopen_recovers(cameras):
    _, ptp = cameras
    camera = open_camera("usb://04a9:3294")
    camera.set_exposure(1 / 60)
    ptp.unplugged = True
    with pytest.raises(CameraDisconnected, match="went away"):
        camera.grab()
    with pytest.raises(CameraDisconnected):
        camera.reopen()
    ptp.unplugged = False
    camera.reopen()
    assert camera.grab().exposure_s == pytest.approx(2 ** (-18 / 3), rel=2e-3)  # exposure restored


@pytest.mark.hardware
def test_a_real_ptp_camera_shoots_a_bracket():
    """On a machine with a camera: STATION_USB=VID:PID pytest -m hardware tests/test_usb.py."""
    import os

    if "STATION_USB" not in os.environ:
        pytest.skip("no PTP camera named: set STATION_USB to its VID:PID")
    camera = open_camera(f"usb://{os.environ['STATION_USB']}")
    assert len(camera.capture_bracket((1 / 250, 1 / 60)).frames) == 2
