"""The V4L2 driver's logic through an injected capture object (OpenCV's VideoCapture interface)
that models a real webcam: exposure applied frames late, clamped by the frame interval,
refused (EACCES) while auto-exposure is on, size and fps rounded, and unplugging."""

from __future__ import annotations

import errno

import cv2
import numpy as np
import pytest

from station.core.errors import CameraDisconnected, StaleFrameError, StationError
from station.drivers import v4l2, v4l2_controls
from station.drivers.sources import open_camera
from station.drivers.v4l2 import V4L2Camera, list_v4l2_devices, open_error
from station.drivers.v4l2_controls import V4L2Controls


class FakeCapture:
    """A static scene seen through a webcam's V4L2 driver, as ``cv2.VideoCapture`` shows it."""

    SIZES = ((640, 480), (320, 240), (160, 120))

    def __init__(self, path: str, *, latency: int = 2, max_fps: float = 30.0, auto_returns: bool = False):
        self.path = path
        self.latency = latency
        self.max_fps = max_fps
        self.auto_returns = auto_returns
        self.props = {
            cv2.CAP_PROP_FRAME_WIDTH: 640.0,
            cv2.CAP_PROP_FRAME_HEIGHT: 480.0,
            cv2.CAP_PROP_FPS: 30.0,
            cv2.CAP_PROP_FOURCC: float(cv2.VideoWriter_fourcc(*"YUYV")),
            cv2.CAP_PROP_AUTO_EXPOSURE: 3.0,  # aperture priority (auto) at power-on
            cv2.CAP_PROP_EXPOSURE: 156.0,
        }
        self.in_flight: list[float] = []
        self.refused = 0
        self.unplugged = False
        self.released = False
        rng = np.random.default_rng(1)
        self.scene = rng.uniform(0.2, 1.0, (48, 64, 3))  # radiance, fixed

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return not self.unplugged

    def get(self, prop: int) -> float:
        return self.props.get(prop, 0.0)

    def set(self, prop: int, value: float) -> bool:
        if prop == cv2.CAP_PROP_EXPOSURE:
            if self.props[cv2.CAP_PROP_AUTO_EXPOSURE] != 1:
                self.refused += 1  # the driver's EACCES
                return False
            longest = int(1e4 / self.props[cv2.CAP_PROP_FPS])  # the frame interval, in 100 µs
            applied = float(min(int(value), longest))
            self.in_flight = [self.props[cv2.CAP_PROP_EXPOSURE]] * self.latency
            self.props[prop] = applied
            if self.auto_returns:  # some UVC firmware turns auto back on after a write
                self.props[cv2.CAP_PROP_AUTO_EXPOSURE] = 3.0
            return True
        if prop == cv2.CAP_PROP_FRAME_WIDTH:
            self.props[prop] = float(min(self.SIZES, key=lambda s: abs(s[0] - value))[0])
        elif prop == cv2.CAP_PROP_FRAME_HEIGHT:
            self.props[prop] = float(min(self.SIZES, key=lambda s: abs(s[1] - value))[1])
        elif prop == cv2.CAP_PROP_FPS:
            self.props[prop] = float(min(value, self.max_fps))
        else:
            self.props[prop] = float(value)
        return True

    def read(self):
        if self.unplugged:
            return False, None
        units = self.in_flight.pop(0) if self.in_flight else self.props[cv2.CAP_PROP_EXPOSURE]
        codes = np.clip(np.rint(self.scene * units * 5.0), 0, 255).astype(np.uint8)
        return True, np.ascontiguousarray(codes[..., ::-1])

    def release(self) -> None:
        self.released = True


def _camera(**options) -> tuple[V4L2Camera, list[FakeCapture]]:
    made: list[FakeCapture] = []
    device_options = {k: options.pop(k) for k in ("auto_returns", "max_fps") if k in options}
    device_latency = options.pop("device_latency", 2)

    def factory(path: str) -> FakeCapture:
        made.append(FakeCapture(path, latency=device_latency, **device_options))
        return made[-1]

    return V4L2Camera("/dev/video7", capture_factory=factory, **options), made


def test_format_size_and_fps_are_read_back_and_differences_said(capsys):
    camera, _ = _camera(width=300, height=250, fps=60, format="MJPG")
    assert camera.applied == {"width": 320, "height": 240, "fps": 30.0, "format": "MJPG"}
    err = capsys.readouterr().err
    assert "asked for width 300, the device applied 320" in err and "fps 60" in err


def test_exposure_switches_to_manual_first_and_reads_back_what_was_applied():
    camera, (device,) = _camera()
    applied = camera.set_exposure(1 / 250)
    assert device.props[cv2.CAP_PROP_AUTO_EXPOSURE] == 1 and applied == pytest.approx(0.004)
    assert device.refused == 0  # manual was set before the write, so none was refused


def test_a_refused_write_after_auto_exposure_came_back_is_retried():
    camera, (device,) = _camera(auto_returns=True)
    camera.set_exposure(1 / 250)
    camera.set_exposure(1 / 60)  # auto-exposure came back on after the first write
    assert device.props[cv2.CAP_PROP_EXPOSURE] == 167


def test_an_exposure_longer_than_the_frame_interval_is_clamped_and_reported(capsys):
    camera, _ = _camera(fps=30)
    applied = camera.set_exposure(0.1)
    assert applied == pytest.approx(0.0333)
    assert "clamped exposure 0.1 s to 0.0333 s (the frame interval is 0.0333333 s)" in capsys.readouterr().err


@pytest.mark.parametrize("told, device_latency", [(2, 2), (0, 2), (0, 4)])
def test_brackets_hold_no_stale_frame_even_when_the_latency_is_underestimated(told, device_latency):
    camera, (device,) = _camera(latency=told, device_latency=device_latency)
    exposures = (0.0005, 0.001, 0.002, 0.004)
    camera.capture_bracket(exposures)  # settles the camera on this bracket's exposures
    bracket = camera.capture_bracket(exposures)
    levels = [f.pixels[..., 1].astype(float).mean() for f in bracket.frames]
    expected = [device.scene[..., 1].mean() * t * 1e4 * 5.0 for t in bracket.exposures_s]
    np.testing.assert_allclose(levels, expected, rtol=0.02)


def test_a_camera_that_never_changes_brightness_raises_stale_frames():
    camera, _ = _camera(latency=0, device_latency=50)
    with pytest.raises(StaleFrameError, match=r"old exposure's brightness 9 frames after a 0.0321× exposure"):
        camera.capture_bracket((0.0005,))


def test_unplugging_raises_disconnected_and_reopen_brings_the_camera_back():
    camera, made = _camera()
    camera.set_exposure(0.002)
    made[0].unplugged = True
    with pytest.raises(CameraDisconnected, match="stopped delivering frames"):
        camera.grab()
    camera.reopen()
    assert made[0].released and len(made) == 2
    assert made[1].props[cv2.CAP_PROP_EXPOSURE] == 20  # the exposure is restored
    assert camera.grab().pixels.shape == (48, 64, 3)


def test_opening_problems_are_one_sentence_with_the_fix(monkeypatch):
    assert "does not exist" in open_error("/dev/video-none-here")

    def refuse(code):
        def fake_open(path, flags):
            raise OSError(code, "nope")

        return fake_open

    monkeypatch.setattr(v4l2.os, "open", refuse(errno.EACCES))
    assert "video group" in open_error("/dev/video0")
    monkeypatch.setattr(v4l2.os, "open", refuse(errno.EBUSY))
    assert "fuser /dev/video0" in open_error("/dev/video0")


def test_the_uri_opens_the_driver_and_names_a_missing_device():
    with pytest.raises(StationError, match="does not exist"):
        open_camera("v4l2:///dev/video-none-here?width=640")
    with pytest.raises(StationError, match="no option 'capture_factory'"):
        open_camera("v4l2:///dev/video0?capture_factory=x")
    with pytest.raises(StationError, match="names no device"):
        open_camera("v4l2://video0")


def test_devices_are_listed_with_their_sysfs_names(tmp_path):
    dev, sysfs = tmp_path / "dev", tmp_path / "sys"
    for name in ("video0", "video1"):
        (dev / name).parent.mkdir(parents=True, exist_ok=True)
        (dev / name).touch()
    (sysfs / "video0").mkdir(parents=True)
    (sysfs / "video0" / "name").write_text("HD Pro Webcam C920\n")
    assert list_v4l2_devices(dev, sysfs) == [
        (f"v4l2://{dev / 'video0'}", "HD Pro Webcam C920"),
        (f"v4l2://{dev / 'video1'}", "unknown device"),
    ]


@pytest.mark.hardware
def test_a_real_v4l2_camera_brackets():
    """On a machine with a webcam: ``pytest -m hardware`` (set STATION_V4L2 to its node)."""
    import os

    path = os.environ.get("STATION_V4L2", "/dev/video0")
    if not os.path.exists(path):
        pytest.skip(f"no V4L2 camera at {path} (set STATION_V4L2 to one)")
    camera = V4L2Camera(path)
    bracket = camera.capture_bracket(camera.default_exposures()[:3])
    assert len(bracket.frames) == 3


class FakeControls:
    """A device's V4L2 controls answering the three ioctls (the patch point
    ``station.drivers.v4l2_controls.IOCTL``): id → (minimum, maximum, step, default, value)."""

    def __init__(self) -> None:
        self.controls = {
            v4l2_controls.EXPOSURE_AUTO: [0, 3, 1, 3, 3],
            v4l2_controls.EXPOSURE_ABSOLUTE: [3, 2047, 1, 156, 156],
            v4l2_controls.EXPOSURE_AUTO_PRIORITY: [0, 1, 1, 1, 1],
        }
        self.calls: list[int] = []

    def __call__(self, fd: int, request: int, buffer: bytearray) -> int:
        self.calls.append(request)
        control = int.from_bytes(buffer[:4], "little")
        if control not in self.controls:
            raise OSError(errno.EINVAL, "Invalid argument")
        minimum, maximum, step, default, value = self.controls[control]
        if request == v4l2_controls.VIDIOC_QUERYCTRL:
            name = b"Exposure Time, Absolute" if control == v4l2_controls.EXPOSURE_ABSOLUTE else b"control"
            buffer[:] = v4l2_controls.QUERYCTRL.pack(control, 1, name, minimum, maximum, step, default, 0)
        elif request == v4l2_controls.VIDIOC_G_CTRL:
            buffer[:] = v4l2_controls.CONTROL.pack(control, value)
        elif request == v4l2_controls.VIDIOC_S_CTRL:
            wanted = v4l2_controls.CONTROL.unpack(buffer)[1]
            if (
                control == v4l2_controls.EXPOSURE_ABSOLUTE
                and self.controls[v4l2_controls.EXPOSURE_AUTO][4] != 1
            ):
                raise OSError(errno.EACCES, "Permission denied")
            self.controls[control][4] = min(max(wanted, minimum), maximum)
        return 0


@pytest.fixture
def controls(monkeypatch, tmp_path):
    fake = FakeControls()
    monkeypatch.setattr(v4l2_controls, "IOCTL", fake)
    node = tmp_path / "video7"
    node.touch()  # the ioctls are faked; the node only has to open
    return fake, str(node)


def test_the_ioctl_layer_queries_reads_and_writes_controls(controls):
    _, node = controls
    device = V4L2Controls(node)
    exposure = device.query(v4l2_controls.EXPOSURE_ABSOLUTE)
    assert exposure == v4l2_controls.ControlRange("Exposure Time, Absolute", 3, 2047, 1, 156)
    assert device.query(0x00980913) is None  # no gain control on this device
    assert not device.set(v4l2_controls.EXPOSURE_ABSOLUTE, 40)  # EACCES while auto-exposure is on
    assert device.set(v4l2_controls.EXPOSURE_AUTO, 1) and device.set(v4l2_controls.EXPOSURE_ABSOLUTE, 40)
    assert device.get(v4l2_controls.EXPOSURE_ABSOLUTE) == 40
    assert v4l2_controls.VIDIOC_QUERYCTRL == 0xC0445624 and v4l2_controls.VIDIOC_S_CTRL == 0xC008561C
    device.close()


def test_the_camera_fixes_the_frame_rate_and_clamps_to_the_real_exposure_range(controls, capsys):
    fake, node = controls
    camera, _ = _camera(controls_factory=lambda path: V4L2Controls(node))
    assert fake.controls[v4l2_controls.EXPOSURE_AUTO_PRIORITY][4] == 0  # no dynamic frame rate
    assert camera.exposure_range_units == (3, 2047)
    assert camera.set_exposure(1e-5) == pytest.approx(3e-4)  # under the device's 3 × 100 µs
    assert "outside its range 0.0003–0.2047 s; using 0.0003 s" in capsys.readouterr().err
    camera.close()
