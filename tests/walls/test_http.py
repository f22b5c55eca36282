"""The web wall: its routes over HTTP fed by the live loop, viewers that are slow or many, the
front door under abuse (a bounded number of viewers, stalled viewers and slowloris clients
dropped, unknown Host names refused, a minimal Server header, ports that cannot be), and the
page in a real headless Chromium (labelled faces, a lighting age that counts up, the banner
when the lighting is stale or the camera is away)."""

from __future__ import annotations

import dataclasses
import http.client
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
from station.walls.http_guard import HostCheck, host_name
from station.walls.probe_view import CUBE_FACES
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT, run_on_fakes, run_station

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
    stalled.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")  # and never reads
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


def _port(wall) -> int:
    return int(wall.url.rsplit(":", 1)[1].rstrip("/"))


def _raw(wall, request: bytes, timeout_s: float = 5.0) -> bytes:
    """The whole answer to one raw request (the wall closes the connection after it)."""
    with socket.create_connection(("127.0.0.1", _port(wall)), timeout=timeout_s) as connection:
        connection.sendall(request)
        answer = b""
        while chunk := connection.recv(65536):
            answer += chunk
    return answer


def _ask(wall, path: str = "/stats.json", host: str | None = "127.0.0.1") -> http.client.HTTPResponse:
    """GET ``path`` with this Host header (None: none at all), through http.client."""
    connection = http.client.HTTPConnection("127.0.0.1", _port(wall), timeout=5)
    connection.putrequest("GET", path, skip_host=True)
    if host is not None:
        connection.putheader("Host", host)
    connection.endheaders()
    response = connection.getresponse()
    response.read()
    connection.close()
    return response


def _grainy_frame(index: int, size: int = 512) -> WallFrame:
    """:func:`_frame` with grain, so its JPEG is the size of a relit frame's (~30 kB)."""
    frame = _frame(index, size)
    grain = np.random.default_rng(index).integers(-8, 9, frame.srgb8.shape)
    srgb8 = np.clip(frame.srgb8 + grain, 0, 255).astype(np.uint8)
    return dataclasses.replace(frame, linear_rgb=srgb8 / 255.0, srgb8=srgb8)


class _Background:
    """Feeds a wall from a thread of its own, one :meth:`step` at a time, until the block ends."""

    interval_s = 0.01

    def __init__(self, wall) -> None:
        self.wall, self.index = wall, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.step(self.index)
            self.index += 1
            time.sleep(self.interval_s)

    def step(self, index: int) -> None:
        raise NotImplementedError


class _Shower(_Background):
    """Shows grainy frames numbered 0, 1, 2… on a wall every 10 ms until it leaves."""

    @property
    def shown(self) -> int:
        return self.index

    def step(self, index: int) -> None:
        self.wall.show(_grainy_frame(index))


def _stalled_viewer(wall) -> socket.socket:
    """A viewer that asks for the stream through a 4 kB receive buffer and never reads it."""
    stalled = socket.socket()
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stalled.connect(("127.0.0.1", _port(wall)))
    stalled.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    return stalled


def _ends(connection: socket.socket, within_s: float = 10.0) -> bool:
    """Whether the server ends the connection (EOF or a reset) before ``within_s`` has passed,
    reading whatever it had sent meanwhile."""
    connection.settimeout(0.5)
    deadline = time.perf_counter() + within_s
    while time.perf_counter() < deadline:
        try:
            if not connection.recv(65536):
                return True
        except TimeoutError:
            continue
        except ConnectionResetError:
            return True
    return False


def _stream_or_503(url: str):
    """An open MJPEG stream, or None when the wall answers 503."""
    try:
        return urllib.request.urlopen(url + "stream.mjpg", timeout=5)
    except urllib.error.HTTPError as error:
        assert error.code == 503 and error.headers["Retry-After"]
        return None


def test_the_viewer_past_the_limit_gets_503_and_a_place_frees_when_a_viewer_leaves():
    wall = open_wall("http://127.0.0.1:0?viewers=2")
    wall.show(_frame(1))
    try:
        streams = [_stream_or_503(wall.url) for _ in range(2)]
        for stream in streams:
            assert len(_mjpeg_frames(stream, 1)) == 1
        assert _stream_or_503(wall.url) is None
        assert _status(wall.url + "stats.json") == 200  # the limit is on streams only
        streams.pop().close()
        deadline = time.perf_counter() + 10
        while (stream := _stream_or_503(wall.url)) is None and time.perf_counter() < deadline:
            time.sleep(0.05)  # until the wall has seen the viewer go
        assert stream is not None and len(_mjpeg_frames(stream, 1)) == 1
        assert _stream_or_503(wall.url) is None  # two again
        stream.close()
        streams[0].close()
    finally:
        wall.close()


@pytest.mark.parametrize("version", ["HTTP/1.0", "HTTP/1.1"])
def test_the_stream_is_framed_for_the_viewers_http_version_and_head_gets_no_body(version):
    """HTTP/1.1 viewers get the parts as chunks, HTTP/1.0 ones as they are, HEAD none at all."""
    wall = open_wall("http://127.0.0.1:0")
    wall.show(_frame(7))
    try:
        with socket.create_connection(("127.0.0.1", _port(wall)), timeout=5) as viewer:
            viewer.sendall(f"GET /stream.mjpg {version}\r\nHost: 127.0.0.1\r\n\r\n".encode())
            data = b""
            while data.count(b"\xff\xd9") < 1:
                data += viewer.recv(65536)
        head, body = data.split(b"\r\n\r\n", 1)
        chunked = b"transfer-encoding: chunked" in head.lower()
        assert chunked == (version == "HTTP/1.1")
        part = body.split(b"\r\n", 1)[1] if chunked else body
        assert part.startswith(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n".encode())
        assert _raw(wall, b"HEAD /stream.mjpg HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n").endswith(b"\r\n\r\n")
    finally:
        wall.close()


def test_a_viewer_that_takes_no_frames_is_closed_after_the_timeout_and_the_others_go_on():
    wall = open_wall("http://127.0.0.1:0?timeout_s=0.5")
    with _Shower(wall) as shower:
        stalled = _stalled_viewer(wall)
        try:
            while shower.shown < 100:  # the stalled viewer's buffers are full long before
                time.sleep(0.05)
            assert _ends(stalled)  # a stream that went on would never end
            with urllib.request.urlopen(wall.url + "stream.mjpg", timeout=5) as stream:
                assert len(_mjpeg_frames(stream, 5)) == 5
        finally:
            stalled.close()
            wall.close()


def test_a_lagging_viewer_skips_frames_instead_of_getting_a_backlog():
    """A viewer that stops reading for a second, then reads again, gets at most the few frames
    already on their way (in the sockets' buffers) before the newest, not the hundred shown
    meanwhile: none were queued for it."""
    wall = open_wall("http://127.0.0.1:0")
    with _Shower(wall) as shower:
        lagging = _stalled_viewer(wall)
        try:
            while shower.shown < 20:
                time.sleep(0.05)
            time.sleep(1.0)  # ~100 frames shown meanwhile, fewer than 128 (levels wrap at 256)
            newest = shower.shown - 1
            lagging.settimeout(5)
            levels = [int(np.median(f)) for f in _mjpeg_frames(lagging.makefile("rb"), 32)]
        finally:
            lagging.close()
            wall.close()
    caught_up = [i for i, level in enumerate(levels) if (level - newest) % 256 < 128]
    assert caught_up and caught_up[0] <= 24, (levels, newest)


def _noisy_frame(index: int, size: int = 1024) -> WallFrame:
    """:func:`_frame` made of noise, so its JPEG is large (~1 MB): a few fill a socket's buffers."""
    srgb8 = np.random.default_rng(index).integers(0, 256, (size, size, 3), dtype=np.uint8)
    return dataclasses.replace(_frame(index, size), linear_rgb=srgb8 / 255.0, srgb8=srgb8)


def _tcp_state_ends(connection: socket.socket, within_s: float) -> bool:
    """Whether the server ends the connection before ``within_s`` has passed, told by the
    socket's TCP state (Linux's ``TCP_INFO``) rather than by reading it, so it stays unread."""
    established = 1  # TCP_ESTABLISHED
    deadline = time.perf_counter() + within_s
    while time.perf_counter() < deadline:
        if connection.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 8)[0] != established:
            return True
        time.sleep(0.05)
    return False


def test_a_client_that_asks_for_pictures_and_never_reads_them_is_closed_after_the_timeout():
    """A hundred pipelined asks for a ~1 MB frame, none of it read, fill the sockets' buffers and
    the wall's; the wall drops that connection after ``timeout_s``, and others are answered."""
    wall = open_wall("http://127.0.0.1:0?timeout_s=1")
    wall.show(_noisy_frame(1))
    try:
        assert len(_get(wall.url + "frame.jpg")[1]) > 500_000
        with socket.socket() as greedy:
            greedy.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            greedy.connect(("127.0.0.1", _port(wall)))
            greedy.sendall(b"GET /frame.jpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n" * 100)
            assert _status(wall.url + "stats.json") == 200  # while it holds its answers
            assert _tcp_state_ends(greedy, within_s=10.0)  # one that went on would never end
        assert _status(wall.url + "stats.json") == 200
    finally:
        wall.close()


def _kept_open(wall) -> tuple[http.client.HTTPConnection, int]:
    """A keep-alive connection that has asked for ``/stats.json``, and the status it got."""
    connection = http.client.HTTPConnection("127.0.0.1", _port(wall), timeout=5)
    connection.request("GET", "/stats.json")
    response = connection.getresponse()
    response.read()
    return connection, response.status


def test_the_connection_past_the_limit_gets_503_and_a_place_frees_when_one_closes():
    wall = open_wall("http://127.0.0.1:0?viewers=1")  # six connections
    try:
        kept = [_kept_open(wall) for _ in range(6)]
        assert [status for _, status in kept] == [200] * 6
        refused, status = _kept_open(wall)
        assert status == 503
        refused.close()
        kept.pop()[0].close()
        deadline = time.perf_counter() + 10
        while (status := _status(wall.url + "stats.json")) == 503 and time.perf_counter() < deadline:
            time.sleep(0.05)  # until the wall has seen it go
        assert status == 200
        for connection, _ in kept:
            connection.close()
    finally:
        wall.close()


@pytest.mark.parametrize(
    ("head", "dribble"),
    [(b"", b""), (b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n", b"X-Slow: 1\r\n")],
    ids=["an idle connection", "a slowloris request"],
)
def test_a_connection_that_sends_no_whole_request_is_closed_after_the_timeout(head, dribble):
    """However long it goes on sending header lines, a head that never ends is closed."""
    wall = open_wall("http://127.0.0.1:0?timeout_s=0.5")
    try:
        with socket.create_connection(("127.0.0.1", _port(wall))) as slow:
            slow.sendall(head)
            slow.settimeout(0.1)
            deadline, ended = time.perf_counter() + 10, False
            while not ended and time.perf_counter() < deadline:
                try:
                    slow.sendall(dribble)  # a line a tenth of a second, never the blank one
                    ended = slow.recv(65536) == b""
                except TimeoutError:
                    continue
                except (BrokenPipeError, ConnectionResetError):
                    ended = True
            assert ended
    finally:
        wall.close()


LOCAL_HOSTS = ["127.0.0.1", "127.0.0.1:{port}", "localhost", "LocalHost:{port}", "[::1]:{port}", "[::1]"]
FOREIGN_HOSTS = [
    "evil.example",
    "evil.example:{port}",
    "127.0.0.1.evil.example",
    "localhost.evil.example:{port}",
    "user@127.0.0.1",
    "127.0.0.1:port",
    "127.0.0.1/x",
    "",
    None,
]


@pytest.mark.parametrize("host", [*LOCAL_HOSTS, "wall.local", "WALL.local:{port}", "10.0.0.5"])
def test_a_wall_answers_its_own_addresses_loopback_names_and_the_names_it_is_given(host):
    wall = open_wall("http://127.0.0.1:0?hosts=wall.local,10.0.0.5")
    try:
        assert _ask(wall, host=host.format(port=_port(wall))).status == 200
    finally:
        wall.close()


@pytest.mark.parametrize("host", [*FOREIGN_HOSTS, "wall.local"], ids=repr)
def test_any_other_host_name_is_refused_with_421(host):
    """DNS rebinding: a page of evil.example whose name now resolves to 127.0.0.1 sends its own
    name. HTTP/1.1 without a Host header at all is aiohttp's 400 before the wall sees it."""
    wall = open_wall("http://127.0.0.1:0")
    try:
        for path in ("/", "/stats.json", "/stream.mjpg", "/frame.jpg", "/nothing"):
            answer = _ask(wall, path, None if host is None else host.format(port=_port(wall)))
            assert answer.status == (400 if host is None else 421)
    finally:
        wall.close()


def test_a_wall_on_every_address_answers_any_address_and_its_names_but_no_other_name():
    everywhere = HostCheck("0.0.0.0", "0.0.0.0", ["wall.local"])
    for host in ("10.0.0.5:8080", "192.168.1.20", "[fe80::1]:8080", "localhost", "wall.local:8080"):
        assert everywhere.allows(host), host
    for host in ("evil.example", "10.0.0.5.evil.example", "", None):
        assert not everywhere.allows(host), host
    assert HostCheck("10.0.0.5", "10.0.0.5").allows("10.0.0.5:80")
    assert not HostCheck("10.0.0.5", "10.0.0.5").allows("localhost")  # not reachable over loopback
    assert host_name("[::1]:8080") == "::1" and host_name("a:b:c") is None


@pytest.mark.parametrize(
    "request_bytes",
    [
        b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
        b"GET /nothing HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
        b"GET /frame.jpg HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
        b"GET / HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n",
        b"NOT HTTP AT ALL\r\n\r\n",
        b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX: " + b"x" * 9000 + b"\r\n\r\n",
    ],
    ids=["200", "404", "503", "421", "400", "a header past 8 kB"],
)
def test_every_answer_says_only_station_in_its_server_header(request_bytes, caplog):
    wall = open_wall("http://127.0.0.1:0")
    try:
        with caplog.at_level("WARNING"):
            head = _raw(wall, request_bytes).split(b"\r\n\r\n")[0].decode()
    finally:
        wall.close()
    servers = [line for line in head.splitlines() if line.lower().startswith("server:")]
    assert servers == ["Server: station"], head
    assert not caplog.records  # what anyone on the network can provoke is no warning, no traceback


@pytest.mark.parametrize(
    ("uri", "sentence"),
    [
        ("http://127.0.0.1:99999", "port must be 0 to 65535"),
        ("http://127.0.0.1:65536", "port must be 0 to 65535"),
        ("http://127.0.0.1:８０", "needs host:port"),
        ("http://127.0.0.1:-1", "needs host:port"),
        ("http://127.0.0.1:0?viewers=0", "viewers=1 or more"),
        ("http://127.0.0.1:0?timeout_s=0", "timeout_s must be a positive"),
        ("http://127.0.0.1:0?timeout_s=inf", "timeout_s must be a positive"),
    ],
)
def test_an_impossible_port_or_limit_is_one_sentence(uri, sentence):
    with pytest.raises(StationError, match=sentence):
        open_wall(uri)


def test_station_run_with_a_port_past_65535_is_one_sentence():
    done = run_station([*run_on_fakes("http://127.0.0.1:99999"), "--frames", "1"])
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "station: error: the http wall's port must be 0 to 65535 (0 takes any free one), not 99999"
    ]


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


class _Feeder(_Background):
    """Feeds a wall as the loop does: frames at ~30 fps and a telemetry record twice a second
    (``changes`` are merged into the next records)."""

    interval_s = 1 / 30

    def __init__(self, wall, lighting_time: float) -> None:
        super().__init__(wall)
        self.lighting_time, self.changes = lighting_time, {}

    def step(self, index: int) -> None:
        self.wall.show(_frame(index))
        if index % 15 == 0:
            self.wall.stats(_record(self.lighting_time, **self.changes))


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
            assert text("site-a") == "this machine"  # one machine: no link to show

            site_a = {"source": "tcp://site-a:5556", "connected": False, "rejected": {"values": 2}}
            feeder.changes = {"lighting_stale": True, "site_a": site_a}
            wait.until(lambda b: "not reachable" in text("banner"))
            assert "Site A (tcp://site-a:5556) is not reachable" in text("banner")
            assert text("site-a") == "not reachable: tcp://site-a:5556 (2 messages dropped)"
    finally:
        browser.quit()
        wall.close()


def test_names_given_with_a_port_or_brackets_are_matched_as_the_host_header_is():
    """``?hosts=[fe80::1],wall.local:8080`` could never match: the Host header's port and
    brackets were dropped but the given names kept theirs."""
    check = HostCheck("127.0.0.1", "127.0.0.1", ["[fe80::1]", "wall.local:8080", " Wall.Two "])
    assert {"fe80::1", "wall.local", "wall.two"} <= check.names
