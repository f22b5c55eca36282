"""Site A and Site B as two real processes on loopback (issue 17's "must show"): a lighting
crosses bit for bit, a late joiner is served at once, Site B marks the lighting stale when Site
A's heartbeats stop and recovers when they come back, wrong keys are refused on both sides,
each malformed message is dropped and counted while the first lighting stays, a recorded
lighting stream replays, and ``station demo --two-sites`` writes the demo's outputs.

Each process is a child of the test (``python -m station ...``, or the scripted Site A of
:mod:`tests.loop.sites.peer`), on a port the system picks, waited on by condition (never by a
sleep), and killed when the test ends however it ends.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from station.core.lighting_decode import decode
from station.core.lighting_message import REJECT_REASONS, Confirm, LightingMessage, encode_lighting
from station.loop.sites.keys import SubscriberKeys, make_keys
from station.loop.sites.subscriber import LightingSubscriber
from tests.conftest import ROOT, SMALL_CAMERA, SMALL_SUBJECT
from tests.loop.sites.peer import good_lighting, origin

DEMO = ROOT / "fixtures" / "demo"
DEMO_CAMERA = f"replay://{DEMO}?loop=1"
ANY_PORT = "tcp://127.0.0.1:0"
SUBJECT_AND_WALL = ("--subject", SMALL_SUBJECT, "--wall", "null:")
START_S = 60.0
"""How long a child may take to start (imports, OpenCL, the first kernels) on a loaded machine."""
WAIT_S = 20.0
"""How long any other condition may take to come true."""
QUICK = """\
[run]
lighting_interval_s = 0.3
stale_lighting_s = 1.5
[sites]
heartbeat_s = 0.2
heartbeat_timeout_s = 1.0
"""
"""Short heartbeats, so a silent Site A shows within a second or two."""


class Child:
    """A child process whose stdout and stderr lines are read as they come (so a full pipe
    never blocks it), with ``stdin`` to write to when asked for."""

    def __init__(self, argv: list[str], *, stdin: bool = False) -> None:
        self.argv = argv
        self.process = subprocess.Popen(
            argv,
            cwd=ROOT,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.out: list[str] = []
        self.err: list[str] = []
        self._readers = [
            threading.Thread(target=self._read, args=(stream, lines), daemon=True)
            for stream, lines in ((self.process.stdout, self.out), (self.process.stderr, self.err))
        ]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream: Any, lines: list[str]) -> None:
        for line in stream:
            lines.append(line)

    @property
    def stdout(self) -> str:
        return "".join(self.out)

    @property
    def stderr(self) -> str:
        return "".join(self.err)

    def wait_for(self, condition: Callable[[], Any], what: str, within_s: float = WAIT_S) -> Any:
        """``condition()``'s first true value, polled until ``within_s``; fails naming ``what``
        (and showing the child's stderr) if the child exits or the time runs out first."""
        deadline = time.monotonic() + within_s
        while True:
            value = condition()
            if value:
                return value
            if self.process.poll() is not None:
                self.finish()
                pytest.fail(f"{what}: {self._name()} exited with {self.process.returncode}\n{self.stderr}")
            if time.monotonic() > deadline:
                pytest.fail(
                    f"{what}: not after {within_s:.0f} s\n{self._name()} stderr:\n{self.stderr[-4000:]}"
                )
            time.sleep(0.05)

    def line(self, prefix: str, within_s: float = START_S) -> str:
        """The first stdout line starting with ``prefix``, waited for."""

        def found() -> str | None:
            return next((line.strip() for line in list(self.out) if line.startswith(prefix)), None)

        return self.wait_for(found, f"a line {prefix!r}", within_s)

    def send(self, text: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(text + "\n")
        self.process.stdin.flush()

    def finish(self, within_s: float = WAIT_S) -> int:
        """Wait for the exit (killing it past ``within_s``) and the last of its output."""
        try:
            code = self.process.wait(timeout=within_s)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"{self._name()} did not exit within {within_s:.0f} s\n{self.stderr[-4000:]}")
        for reader in self._readers:
            reader.join(timeout=5)
        return code

    def terminate(self) -> int:
        """SIGTERM (a clean stop: outputs finished, exit 0), then :meth:`finish`."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGCONT)
            self.process.terminate()
        return self.finish()

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()  # SIGKILL ends a stopped process too
        self.process.wait(timeout=10)
        if self.process.stdin is not None:
            self.process.stdin.close()

    def _name(self) -> str:
        return " ".join(self.argv[2:5])


@pytest.fixture
def spawn() -> Iterator[Callable[..., Child]]:
    """Start a child (``spawn(argv, stdin=...)``); every child is killed at the test's end."""
    children: list[Child] = []

    def start(argv: list[str], *, stdin: bool = False) -> Child:
        children.append(Child(argv, stdin=stdin))
        return children[-1]

    yield start
    for child in children:
        child.kill()


def station(*argv: str) -> list[str]:
    return [sys.executable, "-m", "station", *argv]


def run_station(argv: list[str], within_s: float = START_S) -> subprocess.CompletedProcess:
    """``python -m station ARGV`` to its end, as :func:`tests.conftest.run_station` runs it,
    killed (and the test failed) past ``within_s``."""
    try:
        return subprocess.run(
            station(*argv), capture_output=True, text=True, cwd=ROOT, check=False, timeout=within_s
        )
    except subprocess.TimeoutExpired as error:
        pytest.fail(f"station {' '.join(argv[:3])} did not end within {within_s:.0f} s\n{error.stderr}")


def peer(*argv: str) -> list[str]:
    """The scripted Site A of :mod:`tests.loop.sites.peer`."""
    return [sys.executable, "-m", "tests.loop.sites.peer", *argv]


def publishing(child: Child) -> str:
    """The address a Site A (``station publish`` or the peer) prints once it listens."""
    return child.line("publishing on ").split()[-1]


def telemetry(path: Path) -> list[dict[str, Any]]:
    """The whole lines of a telemetry file written so far."""
    if not path.is_file():
        return []
    text = path.read_text()
    return [json.loads(line) for line in text.splitlines(keepends=True) if line.endswith("\n")]


def record_where(path: Path, test: Callable[[dict[str, Any]], bool], after: int = 0) -> Callable:
    """A condition: the first telemetry record past the first ``after`` for which ``test`` holds."""

    def found() -> dict[str, Any] | None:
        return next((record for record in telemetry(path)[after:] if test(record)), None)

    return found


def config(tmp_path: Path, text: str, name: str = "station.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def receive_lighting(subscriber: LightingSubscriber, within_s: float = WAIT_S) -> LightingMessage:
    """The first lighting message the subscriber decodes (a confirm skipped)."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        for frames in subscriber.receive(0.1):
            message = decode([frame.buffer for frame in frames])
            if not isinstance(message, Confirm):
                return message
    pytest.fail(f"no lighting from {subscriber.endpoint} in {within_s:.0f} s")


def assert_bit_identical(got: np.ndarray, want: np.ndarray, name: str) -> None:
    assert got.dtype == want.dtype and got.shape == want.shape, name
    assert np.ascontiguousarray(got).tobytes() == np.ascontiguousarray(want).tobytes(), name


@pytest.fixture
def keys(tmp_path: Path) -> Path:
    """One Site A and its Site B, as ``station keys`` makes them."""
    return make_keys(tmp_path / "keys")


# 1. a lighting round trip with bit-identical arrays


@pytest.mark.parametrize("maps_dtype", ["float32", "float16"])
def test_a_lighting_crosses_from_one_process_to_another_bit_for_bit(spawn, maps_dtype):
    site_a = spawn(peer("--seed", "7", "--maps-dtype", maps_dtype), stdin=True)
    with LightingSubscriber(publishing(site_a)) as subscriber:
        site_a.send("good")
        message = receive_lighting(subscriber)
    sent = good_lighting(7)
    want = sent
    if maps_dtype == "float16":  # the maps as float16 rounds them, computed the same way here
        rounded = decode(
            [bytes(memoryview(frame)) for frame in encode_lighting(sent, origin(5, 7), maps_dtype="float16")]
        )
        assert isinstance(rounded, LightingMessage)
        want = rounded.lighting
        np.testing.assert_allclose(want.env.radiance, sent.env.radiance, rtol=2.0**-11)
    got = message.lighting
    assert message.origin == origin(5, 7)
    for name in ("directions", "power_rgb", "solid_angle_sr", "ambient_rgb", "sh9", "irradiance"):
        assert_bit_identical(getattr(got.lights, name), getattr(want.lights, name), name)
    assert_bit_identical(got.env.radiance, want.env.radiance, "env radiance")
    assert_bit_identical(got.env.valid, want.env.valid, "env valid")
    assert_bit_identical(got.env.solid_angle_sr, want.env.solid_angle_sr, "env solid angles")
    assert got.specular is not None and want.specular is not None
    assert_bit_identical(got.specular.radiance, want.specular.radiance, "specular")
    assert got.specular.shininess == want.specular.shininess
    assert (got.lights.sequence, got.lights.sampled, got.env.sequence) == (3, 7, 3)


# 2. a late joiner served at once


def test_a_late_joiner_gets_the_lighting_published_before_it_came(spawn, keys):
    site_a = spawn(peer("--keys", str(keys / "site-a")), stdin=True)
    address = publishing(site_a)
    site_a.send("good")  # published once, to nobody; then Site A only waits
    site_a.line("sent good")
    subscriber_keys = SubscriberKeys.load(keys / "site-b")
    with LightingSubscriber(address, keys=subscriber_keys) as first:
        assert receive_lighting(first).origin.sequence == 5
        with LightingSubscriber(address, keys=subscriber_keys) as second:  # a second Site B, later still
            assert receive_lighting(second).origin.sequence == 5
    site_a.process.stdin.close()
    stats = json.loads(site_a.line("stats ").removeprefix("stats "))
    assert site_a.finish() == 0
    # what they got was the last-value snapshot: Site A sent nothing else after its one lighting
    assert stats["snapshots"] >= 2 and stats["sent"] == 1 + stats["snapshots"]


# 3. a stale mark after heartbeats stop, and recovery


def test_site_b_marks_the_lighting_stale_while_site_a_is_silent_and_recovers(spawn, tmp_path):
    quick = config(tmp_path, QUICK)
    site_a = spawn(
        station("publish", "--camera", DEMO_CAMERA, "--bind", ANY_PORT, "--config", quick, "--seconds", "60")
    )
    address = publishing(site_a)
    lines = tmp_path / "telemetry.jsonl"
    site_b = spawn(
        station(
            *("run", "--lighting", address, "--subject", SMALL_SUBJECT, "--wall", "null:", "--config", quick),
            *("--seconds", "60", "--telemetry", str(lines), "--summary", str(tmp_path / "b.json")),
        )
    )

    def live(record: dict) -> bool:
        return record["fps"] > 0 and not record["lighting_stale"] and record["site_a"]["connected"]

    site_b.wait_for(record_where(lines, live), "a fresh lighting on Site B", START_S)
    seen = len(telemetry(lines))
    site_a.process.send_signal(signal.SIGSTOP)  # Site A freezes: no lighting, no heartbeats
    try:
        stale = site_b.wait_for(
            record_where(lines, lambda r: r["lighting_stale"] and not r["site_a"]["connected"], seen),
            "a stale lighting while Site A is stopped",
        )
    finally:
        site_a.process.send_signal(signal.SIGCONT)
    assert stale["fps"] > 0 and stale["frames"] > 0, "the wall went on relighting"
    assert stale["lighting_age_s"] >= 1.0
    assert stale["site_a"]["disconnects"] >= 1
    after = telemetry(lines).index(stale) + 1
    recovered = site_b.wait_for(record_where(lines, live, after), "Site B recovering once Site A is back")
    assert recovered["frames"] > stale["frames"]
    assert recovered["site_a"]["connects"] >= 2 and recovered["site_a"]["applied"] >= 1
    assert site_b.terminate() == 0
    summary = json.loads((tmp_path / "b.json").read_text())
    assert summary["site_a"]["applied"] >= 1 and summary["frames"] >= recovered["frames"]
    assert "STALE" in site_b.stderr or "lost Site A" in site_b.stderr


# 4. wrong keys refused


def test_a_site_b_with_wrong_keys_is_refused_and_both_sides_say_so(spawn, tmp_path, keys):
    other = make_keys(tmp_path / "other-keys")  # another station's keys
    stranger = tmp_path / "stranger"  # a Site B not on the allow list, trusting the right Site A
    shutil.copytree(other / "site-b", stranger)
    shutil.copy(keys / "site-b" / "publisher.key", stranger / "publisher.key")
    fooled = tmp_path / "fooled"  # this Site A's own Site B, given another Site A's public key
    shutil.copytree(keys / "site-b", fooled)
    shutil.copy(other / "site-b" / "publisher.key", fooled / "publisher.key")
    quick = config(tmp_path, QUICK.replace("[run]\n", "[run]\nfirst_lighting_timeout_s = 3\n"))
    site_a = spawn(
        station(
            *("publish", "--camera", SMALL_CAMERA, "--bind", ANY_PORT, "--config", quick),
            *("--keys", str(keys / "site-a"), "--seconds", "60"),
        )
    )
    address = publishing(site_a)
    site_bs = [
        spawn(
            station(
                *("run", "--lighting", address, "--keys", str(folder), "--subject", SMALL_SUBJECT),
                *("--wall", "null:", "--config", quick),
            )
        )
        for folder in (stranger, fooled)
    ]
    with LightingSubscriber(address, keys=SubscriberKeys.load(keys / "site-b")) as allowed:
        assert receive_lighting(allowed).origin.session  # the right keys are served meanwhile
    for site_b in site_bs:
        assert site_b.finish(within_s=START_S) == 2, site_b.stderr
        error = site_b.stderr.strip().splitlines()[-1]
        assert error.startswith("station: error: no lighting from") and "keys" in error
        assert "Traceback" not in site_b.stderr
    assert "refused this Site B" in site_bs[0].stderr  # it was told so by Site A's authenticator
    site_a.wait_for(lambda: "refused a Site B whose key" in site_a.stderr, "Site A logging the stranger")
    site_a.wait_for(lambda: "failed the CURVE handshake" in site_a.stderr, "Site A logging the fooled one")
    assert site_a.terminate() == 0


# 5. each malformed message dropped with the last lighting kept


MALFORMED = [
    ("bad-format", "format"),
    ("bad-version", "version"),
    ("truncated", "arrays"),
    ("nan-power", "values"),
    ("oversized", "size"),
    ("old-sequence", "sequence"),
    ("negative-power", "values"),
]
"""Each malformed message the peer sends, and the reason Site B counts it under (a reason's
warning is logged once until a good lighting comes, so a repeated one is last)."""


def test_each_malformed_message_is_dropped_and_counted_while_the_first_lighting_stays(spawn, tmp_path):
    settings = config(tmp_path, "[sites]\nmax_message_bytes = 65536\n")
    site_a = spawn(peer("--sequence", "5"), stdin=True)
    address = publishing(site_a)
    site_a.send("good")  # Site B gets it as its snapshot when it joins
    lines = tmp_path / "telemetry.jsonl"
    site_b = spawn(
        station(
            *(
                "run",
                "--lighting",
                address,
                "--subject",
                SMALL_SUBJECT,
                "--wall",
                "null:",
                "--config",
                settings,
            ),
            *("--seconds", "60", "--telemetry", str(lines), "--summary", str(tmp_path / "b.json")),
        )
    )
    site_b.wait_for(
        record_where(lines, lambda r: r["site_a"]["applied"] == 1 and r["fps"] > 0),
        "Site B relighting with the good lighting",
        START_S,
    )
    expected = dict.fromkeys(REJECT_REASONS, 0)
    logged = 0
    for name, reason in MALFORMED:
        warns = expected[reason] == 0  # a reason's first drop is logged at once
        logged += warns
        expected[reason] += 1
        site_a.send(name)

        def dropped(reason=reason, count=expected[reason], warns=warns, logs=logged) -> bool:
            """Site B's warning (a reason's first drop) or its telemetry count (any drop)."""
            if warns and site_b.stderr.count("dropped a lighting message") >= logs:
                return True
            records = telemetry(lines)
            return bool(records) and records[-1]["site_a"]["rejected"][reason] >= count

        site_b.wait_for(dropped, f"Site B dropping the {name} message")  # one at a time: none superseded
    site_a.send("confirm")  # Site A says the first lighting still holds
    last = site_b.wait_for(
        record_where(lines, lambda r: r["site_a"]["confirms"] == 1 and r["fps"] > 0),
        "Site B taking the confirm",
    )
    assert last["site_a"]["rejected"] == expected
    assert site_b.terminate() == 0
    summary = json.loads((tmp_path / "b.json").read_text())
    site = summary["site_a"]
    assert site["rejected"] == expected
    assert (site["applied"], site["confirms"], site["sequence"]) == (1, 1, 5)
    assert site["superseded"] == 0
    assert summary["frames"] >= last["frames"] > 0
    assert "the last good lighting stays" in site_b.stderr and "Traceback" not in site_b.stderr


def test_a_lighting_the_relight_kernel_cannot_take_does_not_end_site_b(spawn, tmp_path):
    site_a = spawn(peer(), stdin=True)
    address = publishing(site_a)
    site_a.send("good")
    lines = tmp_path / "telemetry.jsonl"
    site_b = spawn(
        station(
            *("run", "--lighting", address, "--subject", SMALL_SUBJECT, "--wall", "null:"),
            *("--seconds", "60", "--telemetry", str(lines)),
        )
    )
    site_b.wait_for(
        record_where(lines, lambda r: r["site_a"]["applied"] == 1 and r["fps"] > 0),
        "Site B relighting with the good lighting",
        START_S,
    )
    site_a.send("odd-irradiance")  # well formed, but its irradiance map is 8 rows, not 48

    def handled(record: dict) -> bool:  # dropped, or taken with the map made again here
        return record["site_a"]["applied"] + record["site_a"]["rejected"]["arrays"] >= 2

    taken = site_b.wait_for(record_where(lines, handled), "Site B taking the odd lighting")
    after = telemetry(lines).index(taken) + 1
    site_b.wait_for(record_where(lines, lambda r: r["fps"] > 0, after), "Site B relighting after it")
    assert site_b.terminate() == 0


# 6. a recorded lighting stream replayed


def test_a_recorded_lighting_stream_plays_back_into_site_b(spawn, tmp_path):
    quick = config(tmp_path, QUICK)
    site_a = spawn(
        station("publish", "--camera", DEMO_CAMERA, "--bind", ANY_PORT, "--config", quick, "--seconds", "60")
    )
    address = publishing(site_a)
    recorded = tmp_path / "recorded"
    done = run_station(["record", "--source", address, "--frames", "3", "--out", str(recorded)])
    assert done.returncode == 0, done.stderr
    assert site_a.terminate() == 0
    summary = tmp_path / "b.json"
    replayed = run_station(
        [
            *("run", "--lighting", f"replay://{recorded}?stream=lighting0", "--subject", SMALL_SUBJECT),
            *("--wall", "null:", "--frames", "10", "--summary", str(summary)),
        ]
    )
    assert replayed.returncode == 0, replayed.stderr
    result = json.loads(summary.read_text())
    assert result["site_a"]["applied"] >= 1 and result["frames"] == 10


# 7. the two-process demo


def test_the_two_site_demo_writes_the_demo_outputs(tmp_path):
    out = tmp_path / "demo"
    done = run_station(["demo", "--two-sites", "--out", str(out), "--seconds", "1"])
    assert done.returncode == 0, done.stderr
    assert list((out / "frames").glob("frame_*.png"))
    assert (out / "contact_sheet.png").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["site_a"]["applied"] >= 1 and summary["frames"] > 0
    assert summary["site_a"]["rejected"] == dict.fromkeys(summary["site_a"]["rejected"], 0)


# 8. refusals on the command line


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["publish", "--camera", SMALL_CAMERA, "--bind", "tcp://*:5556"], "station keys"),
        (["run", "--camera", "X", "--lighting", "Y", *SUBJECT_AND_WALL], "exclude"),
        (["run", "--lighting", "tcp://10.1.2.3:5556", *SUBJECT_AND_WALL], "station keys"),
    ],
    ids=["publish-off-loopback-without-keys", "camera-and-lighting", "run-off-loopback-without-keys"],
)
def test_the_command_line_refuses_in_one_sentence(argv, said):
    done = run_station(argv)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("station: error: ") and said in line
    assert "Traceback" not in done.stderr
