"""Wall outputs: files, video, the web wall (over HTTP and in a real headless Chromium), the
projector window (SDL's dummy driver), environment faces, and SIGTERM finalising them."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from station.core.errors import StationError
from station.core.imageio import read_image
from station.drivers.environments import load_environment
from station.drivers.sources import open_camera, open_subject
from station.lighting.lights import LightsSettings
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.settings import RunSettings, Settings
from station.loop.telemetry import Telemetry
from station.probe.unwrap import EnvmapSettings
from station.walls import WallFrame, open_wall
from station.walls.probe_view import CUBE_FACES, environment_faces, parse_wall_directions
from tests.conftest import ROOT, SMALL_CAMERA, SMALL_SUBJECT, run_on_fakes

SETTINGS = Settings(envmap=EnvmapSettings(128, 64), lights=LightsSettings(count=32))


def _frame(index: int, size: int = 64) -> WallFrame:
    rng = np.random.default_rng(index)
    linear = rng.random((size, size, 3), dtype=np.float32)
    srgb8 = np.rint(linear * 255).astype(np.uint8)
    return WallFrame(index, linear, srgb8, np.ones((size, size), bool), index, time.perf_counter())


@pytest.mark.parametrize(
    "uri, sentence",
    [
        ("video:out.gif", "writes .mp4"),
        ("video:out.mp4?fps=-1", "must be positive"),
        ("http://127.0.0.1", "host:port"),
        ("http://127.0.0.1:80?x=1", "no option 'x'"),
        ("files:", "needs a folder"),
        ("null:x", "takes no folder"),
        ("window:?display=x", "not a whole number"),
        ("tv:", "is not one of"),
    ],
)
def test_bad_wall_uris_get_one_sentence(uri, sentence, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(StationError, match=sentence):
        open_wall(uri)


def test_video_wall_writes_a_playable_file_only_when_closed(tmp_path):
    path = tmp_path / "wall.mp4"
    wall = open_wall(f"video:{path}?fps=25")
    for index in range(12):
        wall.show(_frame(index))
    assert not path.exists()  # still being written under a temporary name
    wall.close()
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened() and int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    ok, first = capture.read()
    assert ok and first.shape == (64, 64, 3)
    assert not list(tmp_path.glob(".*"))


def test_environment_faces_look_where_they_say():
    env = load_environment("sky", 90)
    faces = environment_faces(env, CUBE_FACES, size=32)
    assert set(faces) == {"front", "right", "back", "left", "up", "down"}
    assert faces["up"].mean() > faces["front"].mean() > faces["down"].mean()  # sky above, ground below
    walls = parse_wall_directions("front:0,0,60;floor:0,-90")
    assert [w.fov_deg for w in walls] == [60.0, 90.0]
    with pytest.raises(StationError, match="name:yaw,pitch"):
        parse_wall_directions("front:0")


def test_faces_wall_rewrites_one_png_per_wall_when_the_lighting_changes(tmp_path):
    wall = open_wall(f"faces:{tmp_path}?walls=front:0,0,90;floor:0,-90,120&size=32")
    wall.show(_frame(0))
    assert not list(tmp_path.iterdir())  # no lighting yet
    wall.lighting(SimpleNamespace(env=SimpleNamespace(radiance=load_environment("sky", 90))))
    wall.show(_frame(1))
    wall.show(_frame(2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["floor.png", "front.png"] and wall.updates == 1
    front, floor = read_image(tmp_path / "front.png"), read_image(tmp_path / "floor.png")
    assert front.shape == (32, 32, 3) and front.mean() > floor.mean()
    with pytest.raises(StationError, match="size"):
        open_wall(f"faces:{tmp_path}?size=3")


def _get(url: str, timeout: float = 5.0) -> tuple[str, bytes]:
    with urllib.request.urlopen(url, timeout=timeout) as response:
        return response.headers["Content-Type"], response.read()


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


def test_http_wall_serves_the_page_frames_probe_faces_and_stats():
    wall = open_wall("http://127.0.0.1:0")
    assert wall.url.startswith("http://127.0.0.1:")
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
    with urllib.request.urlopen(wall.url + "stream.mjpg", timeout=5) as stream:
        assert stream.headers["Content-Type"].startswith("multipart/x-mixed-replace")
        data = b""
        while data.count(b"\xff\xd8") < 2:
            data += stream.read1(65536)
    loop.stop()
    thread.join(30)
    assert not thread.is_alive()


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def test_web_wall_in_headless_chromium_shows_a_frame_and_changing_stats():
    if not (CHROMIUM and CHROMEDRIVER):
        pytest.skip(
            "no Chromium and ChromeDriver here (Debian's chromium and chromium-driver; .ci/run installs them)"
        )
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (the test extra) is not installed")
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.support.ui import WebDriverWait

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
    wall = open_wall("http://127.0.0.1:0")
    loop, thread = _run_in_background([wall], 40.0)
    browser = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        browser.get(wall.url)
        wait = WebDriverWait(browser, 30)
        wait.until(lambda b: b.find_element("tag name", "body").get_attribute("data-frame") == "1")
        width = browser.execute_script("return document.getElementById('live').naturalWidth")
        assert width == 96
        wait.until(lambda b: int(b.find_element("tag name", "body").get_attribute("data-stats-changes")) >= 2)
        stats = json.loads(browser.find_element("id", "stats").text)
        assert "fps" in stats and "latency_ms" in stats
        wait.until(lambda b: b.execute_script("return document.getElementById('probe').naturalWidth") > 0)
    finally:
        browser.quit()
        loop.stop()
        thread.join(30)


def test_window_wall_draws_with_sdl_dummy_driver(monkeypatch):
    pytest.importorskip("pygame", reason="pygame (the window extra) is not installed")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    wall = open_wall("window:?fullscreen=0")
    for index in range(3):
        wall.show(_frame(index))
    assert wall.frames == 3 and wall._screen.get_size() == (64, 64)
    wall.close()


def test_sigterm_finalises_the_video_and_the_last_png_and_exits_0(tmp_path):
    video, folder = tmp_path / "wall.mp4", tmp_path / "frames"
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "station",
            *run_on_fakes(f"video:{video}", f"files:{folder}?exr=0"),
            "--summary",
            str(tmp_path / "summary.json"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.perf_counter() + 60
    while len(list(folder.glob("frame_*.png"))) < 5:
        assert process.poll() is None, process.communicate()[1]
        assert time.perf_counter() < deadline, "no frames after 60 s"
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True
    pngs = sorted(folder.glob("frame_*.png"))
    assert len(pngs) == summary["frames"] == summary["shown"][f"files:{folder}"]
    assert read_image(pngs[-1]).shape == (96, 96, 3)
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == summary["frames"]
    assert not list(Path(tmp_path).rglob(".*"))  # no temporary leftovers
