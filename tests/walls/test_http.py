"""The web wall: its routes over HTTP fed by the live loop, viewers that are slow or many, and
the page in a real headless Chromium (labelled faces, a lighting age that counts up, the
banner when the lighting is stale or the camera is away)."""

from __future__ import annotations

import itertools
import json
import shutil
import socket
import threading
import time
import urllib.error
import urllib.request
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from station.core.errors import StationError
from station.drivers.environments import load_environment
from station.drivers.sources import open_camera, open_subject
from station.lighting.lights import LightsSettings
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.settings import RunSettings, Settings
from station.loop.telemetry import Telemetry
from station.probe.unwrap import EnvmapSettings
from station.walls import WallFrame, open_wall
from station.walls.http import BOUNDARY
from station.walls.probe_view import CUBE_FACES
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT

SETTINGS = Settings(envmap=EnvmapSettings(128, 64), lights=LightsSettings(count=32))


def _frame(index: int, size: int = 64) -> WallFrame:
    """A frame whose grey level (index mod 256) says which it is, through JPEG too."""
    srgb8 = np.full((size, size, 3), index % 256, np.uint8)
    return WallFrame(index, srgb8 / 255.0, srgb8, np.ones((size, size), bool), index, time.perf_counter())


def _lighting() -> SimpleNamespace:
    env = load_environment("sky", 90)
    return SimpleNamespace(env=SimpleNamespace(radiance=env), lights=SimpleNamespace(directions=np.eye(3)))


def _get(url: str, timeout: float = 5.0) -> tuple[str, bytes]:
    with urllib.request.urlopen(url, timeout=timeout) as response:
        return response.headers["Content-Type"], response.read()


def _status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=5) as response:
            return response.status
    except urllib.error.HTTPError as error:
        return error.code


def _run_in_background(walls, seconds: float) -> tuple[LiveLoop, threading.Thread]:
    camera = open_camera(SMALL_CAMERA)
    subject = open_subject(SMALL_SUBJECT)
    pipeline = Pipeline(camera.factory_calibration(), SETTINGS)
    telemetry = Telemetry(period_s=0.2)
    loop = LiveLoop(camera, subject, walls, pipeline, RunSettings(lighting_interval_s=0.2), telemetry)
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    threading.Timer(seconds, loop.stop).start()
    return loop, thread


def _wait_for(url: str, timeout_s: float = 20.0) -> bytes:
    deadline = time.perf_counter() + timeout_s
    while True:
        try:
            return _get(url)[1]
        except OSError:
            if time.perf_counter() > deadline:
                raise
            time.sleep(0.1)


def _mjpeg_frames(stream, count: int) -> list[np.ndarray]:
    """The next ``count`` JPEG parts of an MJPEG stream, decoded."""
    data, frames = b"", []
    while len(frames) < count:
        data += stream.read1(65536)
        while (start := data.find(b"\xff\xd8")) >= 0 and (end := data.find(b"\xff\xd9", start)) >= 0:
            frames.append(cv2.imdecode(np.frombuffer(data[start : end + 2], np.uint8), cv2.IMREAD_COLOR))
            data = data[end + 2 :]
    return frames[:count]


def test_http_wall_serves_the_page_frames_probe_faces_and_stats_from_the_loop():
    wall = open_wall("http://127.0.0.1:0")
    assert wall.url.startswith("http://127.0.0.1:") and wall.url.endswith("/")
    assert wall.url[len("http://127.0.0.1:") : -1].isdigit()
    loop, thread = _run_in_background([wall], 6.0)
    kind, page = _get(wall.url)
    assert kind.startswith("text/html") and b"/stream.mjpg" in page
    jpeg = _wait_for(wall.url + "frame.jpg")
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (96, 96, 3)
    assert _wait_for(wall.url + "probe.jpg")[:2] == b"\xff\xd8"
    assert _wait_for(wall.url + "faces/front.jpg")[:2] == b"\xff\xd8"
    stats = json.loads(_wait_for(wall.url + "stats.json"))
    deadline = time.perf_counter() + 10
    while "fps" not in stats and time.perf_counter() < deadline:
        time.sleep(0.1)
        stats = json.loads(_get(wall.url + "stats.json")[1])
    assert stats["fps"] >= 0 and stats["faces"] == [f.name for f in CUBE_FACES]
    assert stats["face_labels"]["down"] == "Down (−Y: the floor)" and stats["lighting_version"] >= 1
    assert stats["lighting_time"] <= stats["served_time"] <= time.time() + 1
    with urllib.request.urlopen(wall.url + "stream.mjpg", timeout=5) as stream:
        assert stream.headers["Content-Type"] == f"multipart/x-mixed-replace; boundary={BOUNDARY}"
        assert len(_mjpeg_frames(stream, 2)) == 2
    loop.stop()
    thread.join(30)
    assert not thread.is_alive()


@pytest.mark.parametrize(
    "path",
    ["nothing", "faces/nope.jpg", "faces/../stats.json", "faces/%2e%2e/stats.json", "frame.png", "faces/"],
)
def test_http_wall_answers_404_to_anything_but_its_routes(path):
    wall = open_wall("http://127.0.0.1:0")
    try:
        wall.lighting(_lighting())
        assert _status(wall.url + "faces/front.jpg") == 200
        assert _status(wall.url + path) == 404
        assert _status(wall.url + "frame.jpg") == 503  # a route, with nothing to show yet
    finally:
        wall.close()


def test_a_port_in_use_is_one_sentence():
    wall = open_wall("http://127.0.0.1:0")
    try:
        with pytest.raises(StationError, match=r"cannot listen on 127\.0\.0\.1:.*in use"):
            open_wall(wall.url.rstrip("/"))
    finally:
        wall.close()


def test_a_stalled_viewer_holds_up_neither_the_loop_nor_other_viewers():
    wall = open_wall("http://127.0.0.1:0")
    stalled = socket.socket()
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stalled.connect(("127.0.0.1", int(wall.url.rsplit(":", 1)[1].rstrip("/"))))
    stalled.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n")  # and never reads
    stop, shown = threading.Event(), []

    def feed() -> None:
        while not stop.is_set():
            wall.show(_frame(len(shown), size=256))  # ~30 kB of JPEG per frame fills the stalled socket
            shown.append(len(shown))
            time.sleep(0.01)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        while len(shown) < 100:  # the stalled viewer's buffers are full long before
            time.sleep(0.05)
        newest = len(shown) - 1
        with urllib.request.urlopen(wall.url + "stream.mjpg", timeout=5) as stream:
            levels = [int(np.median(f)) for f in _mjpeg_frames(stream, 20)]
        # Levels are frame indices mod 256 (a loaded machine skips many frames): each frame is
        # newer than the one before, and the first is the newest when the viewer came, not a backlog.
        steps = [(later - earlier) % 256 for earlier, later in itertools.pairwise(levels)]
        assert all(0 < step < 128 for step in steps)
        assert (levels[0] - newest) % 256 < 128
    finally:
        stop.set()
        feeder.join(5)
        stalled.close()
        wall.close()


def test_closing_the_wall_ends_the_streams_of_viewers_still_watching():
    wall = open_wall("http://127.0.0.1:0")
    wall.show(_frame(1))
    streams = [urllib.request.urlopen(wall.url + "stream.mjpg", timeout=5) for _ in range(5)]
    for stream in streams:
        assert len(_mjpeg_frames(stream, 1)) == 1
    wall.close()
    for stream in streams:
        assert not stream.read().strip()  # the end of the stream, not a read timing out
        stream.close()
    wall.close()  # a second close (the loop's and a failed start's) does nothing


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def _browser():
    if not (CHROMIUM and CHROMEDRIVER):
        pytest.skip(
            "no Chromium and ChromeDriver here (Debian's chromium and chromium-driver; .ci/run installs them)"
        )
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (the test extra) is not installed")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
    ):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def _record(lighting_time: float, **changes) -> dict:
    """A telemetry record with the fields the loop sends (issue 15's names)."""
    record = {
        "format": "station.telemetry",
        "version": 1,
        "time": time.time(),
        "fps": 29.5,
        "latency_ms": {"p50": 41.2, "p99": 63.0},
        "lights": 128,
        "dropped": {"subject": 0, "null:": 3},
        "warnings": [],
        "stage_ms": {"normals": 2.1, "relight": 9.4},
        "camera": "ok",
        "lighting_time": lighting_time,
        "lighting_age_s": time.time() - lighting_time,
        "lighting_stale": False,
        "startup_s": 3.2,
        "warm": True,
    }
    return {**record, **changes}


class _Feeder:
    """Feeds a wall as the loop does: frames at ~30 fps and a telemetry record twice a second
    (``changes`` are merged into the next records)."""

    def __init__(self, wall, lighting_time: float) -> None:
        self.wall, self.lighting_time, self.changes = wall, lighting_time, {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> _Feeder:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        index = 0
        while not self._stop.is_set():
            self.wall.show(_frame(index))
            if index % 15 == 0:
                self.wall.stats(_record(self.lighting_time, **self.changes))
            index += 1
            time.sleep(1 / 30)


def _age_s(text: str) -> float:
    assert text.startswith("updated ") and text.endswith(" s ago"), text
    return float(text.removeprefix("updated ").removesuffix(" s ago"))


def test_web_wall_in_headless_chromium_labels_the_faces_counts_the_lighting_age_and_warns():
    from selenium.webdriver.support.ui import WebDriverWait

    browser = _browser()
    wall = open_wall("http://127.0.0.1:0")
    wall.lighting(_lighting())
    try:
        with _Feeder(wall, lighting_time=time.time() - 0.4) as feeder:
            browser.get(wall.url)
            wait = WebDriverWait(browser, 30)
            text = lambda id: browser.find_element("id", id).text  # noqa: E731
            wait.until(lambda b: b.find_element("tag name", "body").get_attribute("data-frame") == "1")
            assert browser.execute_script("return document.getElementById('live').naturalWidth") == 64
            wait.until(lambda b: len(b.find_elements("css selector", "#faces figcaption")) == len(CUBE_FACES))
            captions = [e.text for e in browser.find_elements("css selector", "#faces figcaption")]
            assert [c.splitlines()[0] for c in captions] == [w.name.capitalize() for w in CUBE_FACES]
            assert "−Z: where the Site A camera looks" in captions[0] and "+Y: overhead" in captions[4]
            wait.until(
                lambda b: b.execute_script("return document.querySelector('#faces img').naturalWidth") > 0
            )

            wait.until(lambda b: text("lighting-age").startswith("updated"))
            first = _age_s(text("lighting-age"))
            time.sleep(1.2)
            second = _age_s(text("lighting-age"))
            assert 0 <= first < second  # counted up by the page between polls and records
            assert text("fps") == "29.5 fps" and text("latency") == "median 41 ms, 99% under 63 ms"
            assert (
                text("lights") == "128" and text("dropped") == "3 (null 3)" and text("camera") == "connected"
            )
            assert not browser.find_element("id", "banner").is_displayed()

            feeder.changes = {"lighting_stale": True, "camera": "disconnected", "warnings": ["bracket lost"]}
            wait.until(lambda b: b.find_element("id", "banner").is_displayed())
            banner = text("banner")
            assert "lighting is stale" in banner and "Site A camera is disconnected" in banner
            wait.until(lambda b: "bracket lost" in text("warnings"))
            assert text("camera") == "disconnected"
    finally:
        browser.quit()
        wall.close()
