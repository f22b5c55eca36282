"""The pipelined live loop: throughput bookkeeping, telemetry, faults and clean shutdown."""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
import time

import numpy as np
import pytest

from station.core.errors import CameraDisconnected, StationError
from station.core.frames import Bracket
from station.drivers.camera import Camera, DepthSource
from station.drivers.sources import open_camera, open_subject
from station.lighting.lights import LightsSettings
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.queues import Closed, DropOldestQueue
from station.loop.settings import RunSettings, Settings
from station.loop.telemetry import Telemetry
from station.probe.unwrap import EnvmapSettings
from station.subject.tonemap import tonemap_srgb8
from station.walls import Wall, WallFrame
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT

SETTINGS = Settings(envmap=EnvmapSettings(128, 64), lights=LightsSettings(count=32))


class RecordingWall(Wall):
    """Keeps what it is shown (and when), optionally slowly."""

    wants_linear = True

    def __init__(self, name: str = "recording:", delay_s: float = 0.0) -> None:
        self.name = name
        self.delay_s = delay_s
        self.frames: list[WallFrame] = []
        self.shown_at: list[float] = []
        self.lightings = 0
        self.lit_at: list[float] = []
        self.stat_records: list[dict] = []
        self.closed = False

    def show(self, frame: WallFrame) -> None:
        time.sleep(self.delay_s)
        self.frames.append(frame)
        self.shown_at.append(time.perf_counter())

    def lighting(self, lighting) -> None:
        self.lightings += 1
        self.lit_at.append(time.perf_counter())

    def stats(self, stats: dict) -> None:
        self.stat_records.append(stats)

    def close(self) -> None:
        self.closed = True


def _loop(camera: Camera, subject: DepthSource, walls, telemetry=None, **settings) -> LiveLoop:
    pipeline = Pipeline(camera.factory_calibration(), SETTINGS)
    return LiveLoop(camera, subject, walls, pipeline, RunSettings(**settings), telemetry or Telemetry())


def _stop_after(loop: LiveLoop, seconds: float) -> threading.Timer:
    timer = threading.Timer(seconds, loop.stop)
    timer.start()
    return timer


def test_the_queue_drops_its_oldest_item_and_counts_it():
    queue: DropOldestQueue[int] = DropOldestQueue(2)
    for item in range(5):
        queue.put(item)
    assert queue.dropped == 3
    assert queue.get(0) == 3 and queue.get(0) == 4 and queue.get(0.01) is None
    queue.close()
    with pytest.raises(Closed):
        queue.get(0)


def test_put_wait_waits_for_room_and_gives_up_on_stop():
    queue: DropOldestQueue[int] = DropOldestQueue(1)
    queue.put(1)
    stop = threading.Event()
    threading.Timer(0.1, lambda: queue.get(0)).start()
    queue.put_wait(2, stop)  # returns once the timer took item 1
    assert queue.dropped == 0 and queue.get(0) == 2
    queue.put(3)
    stop.set()
    queue.put_wait(4, stop)
    assert queue.get(0) == 3 and queue.get(0) is None


class EightBitWall(RecordingWall):
    """Shows the 8-bit frame only."""

    wants_linear = False


def test_the_linear_frame_comes_only_for_a_wall_that_asks_for_it():
    walls = {"8-bit": EightBitWall("8-bit:"), "linear": RecordingWall()}
    for wall in walls.values():
        with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
            result = _loop(camera, subject, [wall], frames=4).run()
        assert result.frames == 4 and len(wall.frames) == 4
    assert all(f.linear_rgb is None and f.srgb8.any() for f in walls["8-bit"].frames)
    for frame in walls["linear"].frames:  # the device's tone map, against the host's on its linear frame
        codes = tonemap_srgb8(frame.linear_rgb, result.exposure).astype(int)
        assert np.abs(codes - frame.srgb8).max() <= 1
        assert not frame.srgb8[~frame.mask].any()


def test_loop_relights_every_frame_with_telemetry_once_a_period(tmp_path):
    wall, null = RecordingWall(), RecordingWall("slow:", delay_s=0.05)
    telemetry = Telemetry(tmp_path / "telemetry.jsonl", period_s=0.02)  # 40 small frames can take 0.1 s
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(camera, subject, [wall, null], telemetry, frames=40, lighting_interval_s=0.1)
        result = loop.run()
    telemetry.close()
    assert result.frames == 40 and len(wall.frames) == 40
    assert [f.index for f in wall.frames] == list(range(40))
    assert result.shown["slow:"] + result.dropped["slow:"] == 40 and result.dropped["slow:"] > 0
    assert wall.closed and null.closed and wall.lightings >= 1
    assert all(np.isfinite(f.linear_rgb).all() for f in wall.frames)
    records = [json.loads(line) for line in (tmp_path / "telemetry.jsonl").read_text().splitlines()]
    assert records and wall.stat_records
    for key in ("fps", "latency_ms", "stage_ms", "lights", "exposures_s", "warnings", "dropped"):
        assert key in records[-1]
    assert records[-1]["exposures_s"] and records[-1]["lights"] > 0
    assert result.latency_ms["p50"] is not None and result.latency_ms["p99"] >= result.latency_ms["p50"]


def _logged(caplog) -> list[str]:
    return [record.getMessage() for record in caplog.records]


def test_a_camera_dropout_keeps_the_wall_lit_and_is_logged_once(station_log):
    caplog = station_log
    wall = RecordingWall()
    camera = open_camera(f"{SMALL_CAMERA}&dropout_at_s=0.3&dropout_s=2.0")
    with camera, open_subject(SMALL_SUBJECT) as subject:
        telemetry = Telemetry(period_s=0.1)
        loop = _loop(camera, subject, [wall], telemetry, lighting_interval_s=0.05, stale_lighting_s=0.5)
        _stop_after(loop, 3.5)
        start = time.perf_counter()
        result = loop.run()
    assert result.camera_reconnects == 1
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    disconnects = [line for line in warnings if "disconnected" in line]
    assert len(disconnects) == 1 and "last good lighting" in disconnects[0]
    infos = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert any("reconnected after" in line for line in infos)
    # The wall heard of the outage: the camera away and, past 0.5 s of it, the lighting stale.
    away = [r for r in wall.stat_records if r["camera"] == "disconnected"]
    assert away and any(r["lighting_stale"] for r in away)
    # Frames kept coming all through the 2 s outage (from 0.3 s after the first grab).
    during = [t - start for t in wall.shown_at if 0.6 < t - start < 2.2]
    assert len(during) >= 10 and np.max(np.diff([0.6, *during, 2.2])) < 0.5
    assert all(np.isfinite(f.linear_rgb).all() for f in wall.frames)


class _SometimesSaturated(Camera):
    """Every other bracket of the wrapped camera comes back saturated."""

    def __init__(self, inner: Camera) -> None:
        self.inner = inner
        self.source_id = "flaky"
        self.count = 0

    def factory_calibration(self):
        return self.inner.factory_calibration()

    def set_exposure(self, seconds):
        return self.inner.set_exposure(seconds)

    def grab(self):
        return self.inner.grab()

    def default_exposures(self):
        return self.inner.default_exposures()

    def capture_bracket(self, exposures_s=None) -> Bracket:
        bracket = self.inner.capture_bracket(exposures_s)
        self.count += 1
        if self.count % 2 == 0:
            full = (1 << bracket.bit_depth) - 1
            return Bracket.of(
                [dataclasses.replace(f, pixels=np.full_like(f.pixels, full)) for f in bracket.frames]
            )
        return bracket


def test_bad_brackets_are_discarded_with_a_warning(station_log):
    wall = RecordingWall()
    with open_camera(SMALL_CAMERA) as inner, open_subject(SMALL_SUBJECT) as subject:
        camera = _SometimesSaturated(inner)
        loop = _loop(camera, subject, [wall], lighting_interval_s=0.02)
        _stop_after(loop, 1.5)
        result = loop.run()
    assert result.brackets_discarded >= 1 and result.lighting_updates >= 1
    assert any("saturated almost everywhere" in line for line in _logged(station_log))
    assert wall.frames and all(np.isfinite(f.linear_rgb).all() for f in wall.frames)


class _Repeating(_SometimesSaturated):
    """The wrapped camera's first bracket comes back twice."""

    def capture_bracket(self, exposures_s=None) -> Bracket:
        self.count += 1
        if self.count == 1:
            self.first = self.inner.capture_bracket(exposures_s)
        return self.first if self.count <= 2 else self.inner.capture_bracket(exposures_s)


def test_a_bracket_whose_lighting_failed_is_still_stale_when_it_comes_again(station_log):
    with open_camera(SMALL_CAMERA) as inner, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(_Repeating(inner), subject, [RecordingWall()], lighting_interval_s=0.02)
        stages = loop.pipeline.lighting
        assert stages is not None
        light, calls = stages.light, []

        def light_failing_once(bracket, captured_s=None, flicker=None):
            calls.append(bracket)
            if len(calls) == 1:
                raise StationError("the first lighting failed")
            return light(bracket, captured_s, flicker)

        stages.light = light_failing_once
        _stop_after(loop, 1.5)
        result = loop.run()
    logged = _logged(station_log)
    assert any("the first lighting failed" in line for line in logged)
    assert any("repeats frames of the previous bracket (stale)" in line for line in logged)
    assert result.brackets_discarded >= 2 and result.lighting_updates >= 1


class _PoisonedSubject(DepthSource):
    """The fake subject with +inf in the texture of every third frame."""

    def __init__(self, inner: DepthSource) -> None:
        self.inner = inner
        self.count = 0

    def read(self):
        frame = self.inner.read()
        self.count += 1
        if self.count % 3 == 0:
            texture = frame.texture_rgb.copy()
            texture[frame.mask] = np.inf
            return dataclasses.replace(frame, texture_rgb=texture)
        return frame


def test_nan_or_inf_never_reaches_a_wall():
    wall = RecordingWall()
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as inner:
        loop = _loop(camera, _PoisonedSubject(inner), [wall], frames=8)
        result = loop.run()
    assert result.frames == 8 and result.frames_skipped >= 3
    assert all(np.isfinite(f.linear_rgb).all() for f in wall.frames)


def test_a_paced_source_that_outruns_the_shading_drops_its_oldest_frames():
    class Paced(DepthSource):
        """A frame every 0.2 ms, on the source's own clock: ten times faster than shading 96²."""

        paced = True

        def __init__(self, inner):
            self.first = inner.read()
            self.count = 0

        def read(self):
            time.sleep(0.0002)
            self.count += 1
            return dataclasses.replace(self.first, sequence=self.count)

    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as inner:
        subject = Paced(inner)
        loop = _loop(camera, subject, [RecordingWall()], frames=20)
        result = loop.run()
    assert result.frames == 20 and result.dropped["subject"] > 0
    assert subject.count >= 20 + result.dropped["subject"]


def test_the_loop_says_so_when_the_camera_never_gives_a_usable_bracket():
    class Dead(_SometimesSaturated):
        def capture_bracket(self, exposures_s=None):
            self.count = 1  # every bracket saturated
            return super().capture_bracket(exposures_s)

    from station.core.errors import StationError

    with open_camera(SMALL_CAMERA) as inner, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(Dead(inner), subject, [RecordingWall()], first_lighting_timeout_s=0.5)
        with pytest.raises(StationError, match="no usable bracket"):
            loop.run()


class UnpluggedSubject(DepthSource):
    """A depth camera that is unplugged after its second frame and answers again after two tries
    to reopen it, as an RGB-D camera on a loose cable does."""

    paced = True

    def __init__(self) -> None:
        self.inner = open_subject(SMALL_SUBJECT)
        self.reads = 0
        self.tries = 0
        self.plugged = True
        self.source_id = "unplugged"

    def read(self):
        self.reads += 1
        if self.reads == 3:
            self.plugged = False
        if not self.plugged:
            raise CameraDisconnected("the USB cable is out")
        return self.inner.read()

    def reopen(self) -> None:
        self.tries += 1
        if self.tries < 3:
            raise CameraDisconnected("still out")
        self.plugged = True


def test_a_depth_camera_that_is_unplugged_is_reopened_and_the_run_goes_on(station_log):
    subject = UnpluggedSubject()
    with open_camera(SMALL_CAMERA) as camera:
        loop = _loop(camera, subject, [RecordingWall()], frames=6, reconnect_first_s=0.02)
        result = loop.run()
    assert result.frames == 6 and result.subject_reconnects == 1 and subject.tries == 3
    warnings = [r.getMessage() for r in station_log.records if r.levelno == logging.WARNING]
    assert sum("unplugged disconnected" in line for line in warnings) == 1
    assert any("unplugged reconnected after" in r.getMessage() for r in station_log.records)
