"""``realsense://`` without a camera: librealsense's own ``software_device`` sends synthetic depth
(Z16) and colour (RGB8) through a real ``rs.syncer`` into the driver's processing, so the filters,
the alignment, the depth scale and the intrinsics run in the real library, and its recorder
writes the ROS 1 ``.bag`` recordings that the real pipeline plays back. Written for pyrealsense2
2.56 (2.56.5.9235, the version pinned), the last line whose recorder writes ``.bag``; where 2.56
and 2.58 on differ (the alignment's half pixel, ``.db3``), the test says which it expects.

What a software device cannot serve is faked one layer down, and only there: librealsense (2.56
as 2.59) neither lists a software device (``add_to(context)`` keeps only a weak reference to it)
nor opens one through a pipeline, so the list of connected cameras is a stand-in for
``rs.context`` holding software devices, and a camera URI (``station record``) is served by
:class:`SoftwareCamera` in place of :class:`~station.drivers.realsense_feeds.CameraFeed`.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from collections import deque
from dataclasses import dataclass, replace
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from station.cli import main
from station.cli.devices import devices
from station.core.errors import CameraDisconnected, EndOfStream, StationError
from station.core.frames import SubjectFrame
from station.drivers import realsense, realsense_feeds
from station.drivers.realsense import (
    SRGB8_TO_LINEAR,
    RealSenseSubject,
    distortion_px,
    filter_chain,
    record_realsense,
)
from station.drivers.realsense_feeds import librealsense_version, version_at_least
from station.drivers.sources import open_source, open_subject
from station.loop.recording import record
from tests.conftest import SMALL_SUBJECT

rs = pytest.importorskip(
    "pyrealsense2", reason="librealsense's Python wrapper is not installed (pip install 'station[realsense]')"
)

FPS = 30
START_MS = 1.7e12
"""The first frame's timestamp, in ms (global time: the host's epoch clock)."""
SERIAL = "123456789012"
Z0_M = 1.2
"""The plane's depth on the depth camera's optical axis."""
TILT = (0.15, 0.1)
"""The plane z = Z0 + a·x + b·y, in the depth camera's frame (librealsense's axes: y down)."""
COLOUR_FROM_DEPTH_X_M = 0.04
"""Where the depth camera's points lie in the colour camera's frame: 4 cm along x."""


@dataclass(frozen=True)
class Lens:
    """A stream's pinhole (and distortion) as a test writes it."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    model: str = "none"
    coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def intrinsics(self):
        """librealsense's ``rs.intrinsics`` for this lens."""
        lens = rs.intrinsics()
        lens.width, lens.height, lens.fx, lens.fy = self.width, self.height, self.fx, self.fy
        lens.ppx, lens.ppy = self.cx, self.cy
        lens.model, lens.coeffs = getattr(rs.distortion, self.model), list(self.coeffs)
        return lens

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """x/z and y/z of each pixel centre's ray, OpenCV's pixel convention (centres at whole numbers)."""
        u, v = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        return (u - self.cx) / self.fx, (v - self.cy) / self.fy


DEPTH = Lens(96, 72, 80.0, 81.0, 47.25, 35.5)
COLOUR = Lens(128, 96, 110.0, 109.0, 64.5, 47.75)


def plane_depth_m(lens: Lens, colour_from_depth_x_m: float = 0.0) -> np.ndarray:
    """The plane's z-depth through ``lens``, seen from a camera whose frame holds the depth
    camera's points shifted by ``colour_from_depth_x_m`` along x (0: the depth camera itself)."""
    rx, ry = lens.rays()
    a, b = TILT
    return (Z0_M - a * colour_from_depth_x_m) / (1.0 - a * rx - b * ry)


def plane_raw(units_m: float) -> np.ndarray:
    """The plane as the depth sensor's Z16 units."""
    return np.round(plane_depth_m(DEPTH) / units_m).astype(np.uint16)


def colour_image(lens: Lens = COLOUR, shift: int = 0) -> np.ndarray:
    """An RGB8 image whose three channels differ, so a swapped channel shows."""
    u, v = np.meshgrid(np.arange(lens.width), np.arange(lens.height))
    return np.stack([(2 * u + shift) % 256, (3 * v) % 256, np.full_like(u, 200)], axis=-1).astype(np.uint8)


def _video_stream(kind, uid: int, lens: Lens, fmt, bpp: int):
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = kind, 0, uid
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = lens.width, lens.height, FPS, bpp, fmt
    stream.intrinsics = lens.intrinsics()
    return stream


class SoftwareCamera:
    """A RealSense made of librealsense's software_device (a FrameFeed): a depth sensor and a
    colour sensor whose frames, queued by the test, reach the driver through a real syncer, one
    scene per ``wait_for_frames``, at most ``FPS`` a second as a camera sends them (so that a
    recording plays back at a camera's pace); recorded by librealsense's recorder when
    ``record_to`` is given."""

    paced = True
    live = True

    def __init__(
        self,
        depth: Lens = DEPTH,
        colour: Lens = COLOUR,
        *,
        depth_units_m: float = 1e-3,
        record_to: Path | None = None,
        name: str = f"realsense:{SERIAL}",
    ) -> None:
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.serial_number, SERIAL)
        self.depth_sensor = self.device.add_sensor("Stereo Module")
        self.colour_sensor = self.device.add_sensor("RGB Camera")
        self.depth_profile = self.depth_sensor.add_video_stream(
            _video_stream(rs.stream.depth, 0, depth, rs.format.z16, 2), True
        )
        self.colour_profile = self.colour_sensor.add_video_stream(
            _video_stream(rs.stream.color, 1, colour, rs.format.rgb8, 3), True
        )
        self.depth_sensor.add_read_only_option(rs.option.depth_units, depth_units_m)
        self.depth_sensor.add_read_only_option(rs.option.stereo_baseline, 50.0)  # mm, for disparity
        extrinsics = rs.extrinsics()
        extrinsics.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        extrinsics.translation = [COLOUR_FROM_DEPTH_X_M, 0.0, 0.0]
        self.depth_profile.register_extrinsics_to(self.colour_profile, extrinsics)
        self.device.create_matcher(rs.matchers.dlr_c)
        self.depth_units_m, self.depth, self.colour = depth_units_m, depth, colour
        self.record_to, self.name = record_to, name
        self.scenes: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self.pushed: list[tuple[int, float]] = []
        self.unplugged = False
        self.created_s = time.monotonic()
        self.syncer = None
        self._recorder = None

    def queue(self, depth_raw: np.ndarray, colour_rgb: np.ndarray) -> None:
        self.scenes.append((depth_raw, colour_rgb))

    def _pairs(self):
        return ((self.depth_sensor, self.depth_profile), (self.colour_sensor, self.colour_profile))

    def start(self):
        if self.unplugged:
            raise StationError("no RealSense camera is connected")
        if self.record_to is not None:
            self._recorder = rs.recorder(str(self.record_to), self.device)
        self.syncer = rs.syncer(8)
        for sensor, profile in self._pairs():
            sensor.open(profile)
            sensor.start(self.syncer)
            sensor.set_metadata(rs.frame_metadata_value.actual_fps, FPS * 1000)  # the syncer's fps
        # A syncer pairs two streams only from their second frames on: send a first, blank pair.
        self._push(np.zeros((self.depth.height, self.depth.width), np.uint16), colour_image(self.colour) * 0)
        while self.syncer.poll_for_frames():
            pass
        return self.device

    def _push(self, depth_raw: np.ndarray, colour_rgb: np.ndarray) -> None:
        number = len(self.pushed)
        time.sleep(max(0.0, self.created_s + number / FPS - time.monotonic()))
        timestamp_ms = START_MS + number * 1000.0 / FPS
        for (sensor, profile), pixels, bpp in zip(
            self._pairs(), (depth_raw, colour_rgb), (2, 3), strict=True
        ):
            frame = rs.software_video_frame()
            frame.pixels, frame.bpp, frame.stride = pixels, bpp, pixels.shape[1] * bpp
            frame.timestamp, frame.domain = timestamp_ms, rs.timestamp_domain.global_time
            frame.frame_number, frame.profile = number, profile.as_video_stream_profile()
            frame.depth_units = self.depth_units_m
            sensor.on_video_frame(frame)
        self.pushed.append((number, timestamp_ms))

    def wait_for_frames(self, timeout_ms: int):
        if self.scenes:
            self._push(*self.scenes.popleft())
        return self.syncer.wait_for_frames(timeout_ms)

    def ended(self) -> bool:
        return False

    def stop(self) -> None:
        if self.syncer is not None:
            for sensor, _ in self._pairs():
                sensor.stop()
                sensor.close()
        self.syncer = self._recorder = None  # releasing the recorder completes its file


def software_camera_feed(scenes: list[tuple[np.ndarray, np.ndarray]]) -> type:
    """A stand-in for CameraFeed (the options open_realsense reads are its signature's) that
    serves ``scenes`` from a software camera."""

    class SoftwareCameraFeed(SoftwareCamera):
        def __init__(self, serial: str, *, record_to: Path | None = None) -> None:
            super().__init__(record_to=record_to, name=f"realsense:{serial}")
            for scene in scenes:
                self.queue(*scene)

    return SoftwareCameraFeed


class ListingContext:
    """``rs.context`` as far as listing cameras goes, holding software devices (which a real
    context does not list)."""

    def __init__(self, *described: tuple[str, str]) -> None:
        self.devices = []
        for serial, name in described:
            device = rs.software_device()
            device.register_info(rs.camera_info.serial_number, serial)
            device.register_info(rs.camera_info.name, name)
            self.devices.append(device)

    def query_devices(self):
        return self.devices


def read_one(camera: SoftwareCamera, **options) -> SubjectFrame:
    with RealSenseSubject(camera, **options) as subject:
        return subject.read()


def test_a_plane_comes_out_in_metres_by_the_devices_own_depth_scale():
    units = 1e-4  # not librealsense's default 1 mm: the device's scale must be the one used
    camera = SoftwareCamera(depth_units_m=units)
    raw = plane_raw(units)
    raw[20:30, 40:50] = 0
    camera.queue(raw, colour_image())
    with RealSenseSubject(camera, align="depth") as subject:
        frame = subject.read()
        assert subject.depth_scale_m == pytest.approx(units, rel=1e-6)
    assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (DEPTH.height, DEPTH.width)
    present = raw > 0
    np.testing.assert_allclose(frame.depth_m[present], raw[present] * units, rtol=1e-6)
    assert np.isnan(frame.depth_m[~present]).all() and not frame.mask[~present].any()
    assert frame.mask[present].all()
    lens = frame.intrinsics
    assert (lens.width, lens.height) == (DEPTH.width, DEPTH.height)
    assert (lens.fx, lens.fy, lens.cx, lens.cy) == pytest.approx((DEPTH.fx, DEPTH.fy, DEPTH.cx, DEPTH.cy))
    number, timestamp_ms = camera.pushed[-1]
    assert (frame.sequence, frame.timestamp_s) == (number, pytest.approx(timestamp_ms / 1000.0))
    assert frame.source_id == f"realsense:{SERIAL}"


def test_alignment_puts_depth_on_the_colour_grid_as_the_plane_reprojects():
    units = 1e-4
    camera = SoftwareCamera(depth_units_m=units)
    colour = colour_image()
    camera.queue(plane_raw(units), colour)
    frame = read_one(camera)  # align=color, the default
    assert frame.depth_m.shape == (COLOUR.height, COLOUR.width)
    lens = frame.intrinsics
    assert (lens.fx, lens.fy, lens.cx, lens.cy) == pytest.approx((COLOUR.fx, COLOUR.fy, COLOUR.cx, COLOUR.cy))
    seen = np.isfinite(frame.depth_m)
    assert seen.mean() > 0.8  # all but the border the depth camera does not see
    # librealsense spreads each depth pixel over its footprint on the colour grid and keeps the
    # nearer where footprints overlap. Before 2.58 its x86 (SSE) align rounds the footprint's
    # corners p to round(p + 0.5), not trunc(p + 0.5), so colour pixel (u, v) takes the depth that
    # lands on the cell around (u - 0.5, v - 0.5): the plane seen through a principal point half a
    # pixel on. That cell's depth is the plane's, or a neighbour's up to one depth pixel's step
    # nearer (the nearest footprint meeting the cell), or at most half a step deeper (the one
    # holding its centre, at most half a depth pixel off).
    plane = plane_depth_m(DEPTH)
    step = np.abs(np.diff(plane, axis=1)).max() + np.abs(np.diff(plane, axis=0)).max()
    half = 0.0 if version_at_least(librealsense_version(), (2, 58)) else 0.5
    seen_from = replace(COLOUR, cx=COLOUR.cx + half, cy=COLOUR.cy + half)

    def within_a_step(truth: np.ndarray) -> np.ndarray:
        error = (frame.depth_m - truth)[seen]
        return (error >= -step) & (error <= step / 2)

    assert within_a_step(plane_depth_m(seen_from, COLOUR_FROM_DEPTH_X_M)).all()
    assert within_a_step(plane_depth_m(seen_from)).mean() < 0.1  # so the check above sees the extrinsics
    np.testing.assert_array_equal(frame.texture_rgb, SRGB8_TO_LINEAR[colour])  # colour as it came


def test_align_depth_resamples_colour_onto_the_depth_grid():
    camera = SoftwareCamera()
    camera.queue(plane_raw(1e-3), colour_image())
    frame = read_one(camera, align="depth")
    assert frame.texture_rgb.shape == (DEPTH.height, DEPTH.width, 3)
    assert frame.texture_rgb.dtype == np.float32
    # Where each depth pixel's point falls in the colour image (red = 2 × the colour column).
    rx, _ = DEPTH.rays()
    column = COLOUR.fx * (rx + COLOUR_FROM_DEPTH_X_M / plane_depth_m(DEPTH)) + COLOUR.cx
    inside = (column > 0.5) & (column < COLOUR.width - 1.5)
    codes = np.abs(frame.texture_rgb[..., :1] - SRGB8_TO_LINEAR).argmin(axis=-1)
    footprint_px = COLOUR.fx / DEPTH.fx  # a depth pixel's width on the colour grid
    assert np.abs(codes / 2 - column)[inside].max() <= footprint_px  # a colour pixel under it
    np.testing.assert_array_equal(frame.texture_rgb[..., 2][inside], SRGB8_TO_LINEAR[200])
    outside = (column < -0.5 - footprint_px) | (column > COLOUR.width - 0.5 + footprint_px)
    assert outside.any() and (frame.texture_rgb[outside] == 0).all()  # no colour seen there


def test_the_filters_are_librealsenses_in_its_order():
    chain = filter_chain(decimation=2, spatial=True, temporal=True, hole_filling=True)
    assert [type(block).__name__ for block in chain] == [
        "decimation_filter",
        "disparity_transform",
        "spatial_filter",
        "temporal_filter",
        "disparity_transform",
        "hole_filling_filter",
    ]
    assert filter_chain(decimation=1, spatial=False, temporal=False, hole_filling=False) == []


def test_hole_filling_fills_a_hole():
    raw = plane_raw(1e-3)
    raw[30:34, 40:44] = 0
    frames = {}
    for hole_filling in (False, True):
        camera = SoftwareCamera()
        camera.queue(raw, colour_image())
        frames[hole_filling] = read_one(camera, align="depth", hole_filling=hole_filling)
    assert np.isnan(frames[False].depth_m[30:34, 40:44]).all()
    filled = frames[True].depth_m[30:34, 40:44]
    np.testing.assert_allclose(filled, plane_depth_m(DEPTH)[30:34, 40:44], atol=5e-3)


def test_decimation_and_smoothing_run_through_librealsense():
    camera = SoftwareCamera()
    for _ in range(3):  # the temporal filter works across frames
        camera.queue(plane_raw(1e-3), colour_image())
    with RealSenseSubject(camera, align="depth", decimation=2, spatial=True, temporal=True) as subject:
        frame = [subject.read() for _ in range(3)][-1]
    assert frame.depth_m.shape == (DEPTH.height // 2, DEPTH.width // 2)
    assert frame.intrinsics.fx == pytest.approx(DEPTH.fx / 2, rel=0.02)
    truth = plane_depth_m(DEPTH)[::2, ::2]
    assert np.nanmedian(np.abs(frame.depth_m - truth)) < 3e-3


def test_a_distorted_stream_warns_once_that_it_is_taken_as_a_pinhole(capsys):
    coeffs = (0.08, -0.02, 0.0, 0.0, 0.01)
    distorted = Lens(128, 96, 110.0, 109.0, 64.5, 47.75, "inverse_brown_conrady", coeffs)
    assert distortion_px(COLOUR.intrinsics()) == 0.0
    assert distortion_px(distorted.intrinsics()) > 1.0
    camera = SoftwareCamera(colour=distorted)
    for _ in range(2):
        camera.queue(plane_raw(1e-3), colour_image())
    with RealSenseSubject(camera) as subject:
        subject.read()
        subject.read()
    assert len(subject.warnings) == 1
    assert "inverse_brown_conrady distortion moves pixels by up to" in subject.warnings[0]
    assert "warning:" in capsys.readouterr().err


def test_frames_that_stop_are_a_disconnect_and_reopen_recovers():
    camera = SoftwareCamera()
    camera.queue(plane_raw(1e-3), colour_image())
    with RealSenseSubject(camera, timeout_s=0.2) as subject:
        subject.read()
        with pytest.raises(
            CameraDisconnected, match=r"delivered no depth and colour frames for 0\.2 s"
        ) as caught:
            subject.read()
        assert "\n" not in str(caught.value)
        camera.unplugged = True
        with pytest.raises(CameraDisconnected, match="no RealSense camera is connected"):
            subject.reopen()
        camera.unplugged = False
        camera.queue(plane_raw(1e-3), colour_image(shift=7))
        subject.reopen()
        frame = subject.read()
    assert frame.sequence == camera.pushed[-1][0]
    np.testing.assert_array_equal(frame.texture_rgb, SRGB8_TO_LINEAR[colour_image(shift=7)])


def _scenes(count: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(plane_raw(1e-3) + 10 * k, colour_image(shift=k)) for k in range(count)]


@pytest.mark.parametrize("pace", [True, False], ids=["recorded pace", "as fast as read"])
def test_station_record_writes_a_recording_that_plays_back_the_same_frames(
    tmp_path, monkeypatch, capsys, pace
):
    live = SoftwareCamera()
    for scene in _scenes(6):
        live.queue(*scene)
    with RealSenseSubject(live) as subject:
        expected = {frame.sequence: frame for frame in (subject.read() for _ in range(6))}
    monkeypatch.setattr(realsense, "CameraFeed", software_camera_feed(_scenes(6)))
    out = tmp_path / "take.bag"
    assert main(["record", "--source", f"realsense://{SERIAL}", "--frames", "6", "--out", str(out)]) == 0
    assert "recorded 1 source(s)" in capsys.readouterr().out
    assert out.is_file() and [path.name for path in tmp_path.iterdir()] == [out.name]
    assert out.read_bytes().startswith(b"#ROSBAG V2.0\n")  # a ROS 1 bag, as users' recordings are
    played = {}
    with open_source(f"realsense://{out}?pace={int(pace)}&timeout_s=0.5") as replay:
        assert replay.paced is pace
        with pytest.raises(EndOfStream):
            while True:
                frame = replay.read()
                played[frame.sequence] = frame
    # 0 is the camera's first, blank frame; at the recorded pace a frame not read in time gives
    # way to the next, as a camera's would.
    assert max(expected) in played and set(played) <= {0, *expected}
    if not pace:
        assert sorted(played) == [0, *sorted(expected)]  # as fast as read: every frame
    played.pop(0, None)
    for sequence, again in played.items():
        frame = expected[sequence]
        np.testing.assert_array_equal(again.depth_m, frame.depth_m)
        np.testing.assert_array_equal(again.texture_rgb, frame.texture_rgb)
        assert (again.intrinsics, again.timestamp_s) == (frame.intrinsics, frame.timestamp_s)


def test_a_looped_recording_plays_again_from_its_start(tmp_path, monkeypatch):
    monkeypatch.setattr(realsense, "CameraFeed", software_camera_feed(_scenes()))
    out = record_realsense(f"realsense://{SERIAL}", 3, tmp_path / "take.bag")
    with open_subject(f"realsense://{out}?loop=1&timeout_s=0.5") as replay:
        frames = [replay.read() for _ in range(10)]  # 2.5 times round its 4 frames
    depths = [frame.depth_m for frame in frames]
    came_round = [
        later
        for later in range(4, 10)
        if any(np.array_equal(depths[later], d, equal_nan=True) for d in depths[:4])
    ]
    assert len(came_round) >= 5  # the recording played again from its start ...
    sequences = [frame.sequence for frame in frames]
    stamps = [frame.timestamp_s for frame in frames]
    assert all(b > a for a, b in itertools.pairwise(sequences))  # ... numbered and timed on, so a
    assert all(b > a for a, b in itertools.pairwise(stamps))  # fixture recorded from it replays paced


@pytest.mark.parametrize(
    "sources, message",
    [
        ([f"realsense://{SERIAL}", SMALL_SUBJECT], "holds one realsense:// camera and nothing else"),
        ([SMALL_SUBJECT], "holds one realsense:// camera and nothing else"),
    ],
)
def test_a_recording_file_takes_one_realsense_camera_only(tmp_path, sources, message):
    with pytest.raises(StationError, match=message):
        record(sources, 2, tmp_path / "mixed.bag")
    assert list(tmp_path.iterdir()) == []


def test_a_recording_is_a_bag_another_suffix_and_an_existing_file_are_refused(tmp_path, capsys):
    command = ["record", "--source", f"realsense://{SERIAL}", "--frames", "2", "--out"]
    assert main([*command, str(tmp_path / "take.db3")]) == 2
    assert "RealSense recordings are .bag files; name the recording take.bag" in capsys.readouterr().err
    taken = tmp_path / "take.bag"
    taken.write_bytes(b"")
    with pytest.raises(StationError, match="already exists; choose a new name or pass --overwrite"):
        record_realsense(f"realsense://{SERIAL}", 2, taken)
    with pytest.raises(StationError, match="is a recording already"):
        record_realsense(f"realsense://{taken}", 2, tmp_path / "copy.bag")
    assert sorted(path.name for path in tmp_path.iterdir()) == [taken.name]


def test_librealsense_2_58_and_later_write_db3_only_and_2_56_reads_no_db3(tmp_path, monkeypatch):
    installed = librealsense_version()
    assert installed == metadata.version("pyrealsense2") and installed[0].isdigit()  # 2.56: no __version__
    assert version_at_least("2.58.1.10000", (2, 58)) and not version_at_least("2.56.5.9235", (2, 58))
    assert not version_at_least("unknown", (2, 58))
    monkeypatch.setattr(realsense, "librealsense_version", lambda: "2.59.1.11053")
    with pytest.raises(
        StationError, match=r"^librealsense 2\.59\.1\.11053 records \.db3 files only"
    ) as caught:
        record_realsense(f"realsense://{SERIAL}", 2, tmp_path / "take.bag")
    assert "pyrealsense2<2.57" in str(caught.value) and "\n" not in str(caught.value)
    monkeypatch.setattr(realsense_feeds, "librealsense_version", lambda: "2.56.5.9235")
    ros2 = tmp_path / "take.db3"
    ros2.write_bytes(b"SQLite format 3\0")
    with pytest.raises(
        StationError, match=r"ROS 2 recording, which librealsense plays from 2\.58 on, and this"
    ):
        open_subject(f"realsense://{ros2}")
    assert sorted(path.name for path in tmp_path.iterdir()) == [ros2.name]


def test_a_serial_not_connected_names_those_that_are(monkeypatch):
    monkeypatch.setattr(
        rs, "context", lambda: ListingContext(("111", "Intel RealSense D435"), ("222", "D455"))
    )
    with pytest.raises(StationError) as caught:
        open_subject("realsense://999")
    assert str(caught.value) == (
        "no RealSense camera with serial 999 is connected; connected: 111 (Intel RealSense D435); 222 (D455)"
    )
    monkeypatch.setattr(rs, "context", lambda: ListingContext())
    with pytest.raises(StationError, match=r"^no RealSense camera is connected$"):
        open_subject("realsense://")


def test_station_devices_lists_the_cameras(monkeypatch, capsys):
    monkeypatch.setattr(rs, "context", lambda: ListingContext(("111", "Intel RealSense D435")))
    assert devices(argparse.Namespace()) == 0
    out = capsys.readouterr().out
    assert "RealSense cameras (depth and colour, through librealsense):" in out
    assert "realsense://111" in out and "Intel RealSense D435" in out


def test_without_pyrealsense2_the_uri_names_the_install_command(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import pyrealsense2 now fails
    with pytest.raises(StationError, match=r"pip install 'station\[realsense\]'$") as caught:
        open_subject("realsense://")
    assert "\n" not in str(caught.value)
    assert devices(argparse.Namespace()) == 0
    assert "none listed: realsense:// sources need librealsense's Python wrapper" in capsys.readouterr().out


@pytest.mark.parametrize(
    "uri, message",
    [
        ("realsense://?align=left", "align='left' is not color"),
        ("realsense://?decimation=9", "decimation=9 must be from 1"),
        ("realsense://?width=0", "width=0, height=480, fps=30 must be positive"),
        ("realsense://?timeout_s=0", "timeout_s=0.0 must be positive"),
        ("realsense://?spatial=maybe", "spatial='maybe' is not a yes/no value"),
        ("realsense://?colour=1", "has no option 'colour'; it takes align, decimation, fps, height,"),
        ("realsense://?loop=1", "has no option 'loop'"),
        (
            "realsense:///take.db3?fps=30",
            "has no option 'fps'; it takes align, decimation, hole_filling, loop,",
        ),
        ("realsense:///no/such/take.db3", "recording /no/such/take.db3 does not exist"),
    ],
)
def test_bad_uris_say_what_is_wrong_in_one_sentence(uri, message):
    with pytest.raises(StationError, match=message) as caught:
        open_subject(uri)
    assert "\n" not in str(caught.value)


@pytest.mark.hardware
def test_a_real_camera_streams_depth_in_metres():
    """On a machine with a RealSense: ``pytest -m hardware`` (STATION_REALSENSE=SERIAL picks one)."""
    with open_subject(f"realsense://{os.environ.get('STATION_REALSENSE', '')}") as subject:
        frame = subject.read()
    assert frame.depth_m.shape == (480, 640) and frame.mask.any()
    assert 0.1 < np.nanmedian(frame.depth_m) < 10.0


def test_a_pause_in_a_recording_is_waited_out_not_taken_for_a_disconnect(tmp_path, monkeypatch):
    class Pausing(software_camera_feed(_scenes(5))):  # type: ignore[misc]
        def wait_for_frames(self, timeout_ms: int):
            if len(self.pushed) == 3:
                self.created_s += 1.5  # the camera stalls 1.5 s before its third scene
            return super().wait_for_frames(timeout_ms)

    monkeypatch.setattr(realsense, "CameraFeed", Pausing)
    out = tmp_path / "pause.bag"
    record_realsense(f"realsense://{SERIAL}", 5, out)
    with open_source(f"realsense://{out}?timeout_s=0.5") as replay:
        sequences = []
        with pytest.raises(EndOfStream):
            while True:
                sequences.append(replay.read().sequence)
    assert sequences[-1] == 5 and sequences == sorted(sequences)  # played on past the pause, once
