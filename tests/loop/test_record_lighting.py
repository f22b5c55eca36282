"""``station record --source tcp://…`` (issue 17): Site A's messages recorded byte for byte from a
publisher in this process, checked by ``station replay``, refused when Site A stays silent, and
replayed to a Site B that takes every loop pass."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from station.cli import main
from station.core.errors import FixtureError, StationError
from station.core.timing import StageTimes
from station.drivers.fixture import Fixture
from station.drivers.replay import ReplayLighting
from station.loop.recording import record, verify_fixture
from station.loop.results import RunResult
from station.loop.settings import Settings, SitesSettings
from station.loop.sites.keys import PublisherKeys, make_keys
from station.loop.sites.lighting_sources import open_lighting
from station.loop.sites.publisher import LightingPublisher
from station.loop.sites.remote_worker import RemoteLightingWorker
from station.loop.telemetry import Telemetry
from tests.drivers.test_replay_lighting import read_all, site_a_message, site_a_messages, write_lighting

TIMEOUT_S = 3.0


@contextmanager
def site_a(keys: PublisherKeys | None = None) -> Iterator[tuple[str, dict[bytes, list[bytes]]]]:
    """Site A in this process, publishing its next message every 20 ms from a thread: its
    address, and what it sent by header (read it once the block has ended)."""
    sent: dict[bytes, list[bytes]] = {}
    stop = threading.Event()
    with LightingPublisher("tcp://127.0.0.1:0", keys=keys) as publisher:

        def publish() -> None:
            k = 0
            while not stop.wait(0.02):
                frames = site_a_message(k)
                sent[frames[0]] = frames
                publisher.publish(frames, keep=k % 2 == 0)
                k += 1

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        try:
            yield publisher.address, sent
        finally:
            stop.set()
            thread.join()


def test_site_a_messages_are_recorded_byte_for_byte(tmp_path):
    with site_a() as (address, sent):
        out = record([address], 4, tmp_path / "fx", lighting_timeout_s=TIMEOUT_S)
    fixture = Fixture(out)
    assert fixture.stream_names("lighting") == ["lighting0"]
    assert fixture.streams["lighting0"]["uri"] == address
    replayed = read_all(ReplayLighting(str(out), pace=False))
    assert len(replayed) == 4
    for frames in replayed:
        assert frames == sent[frames[0]]
    times = fixture.timestamps("lighting0")
    assert times == sorted(times)


def test_record_and_replay_from_the_command_line_with_keys(tmp_path, capsys):
    keys = make_keys(tmp_path / "keys")
    out = tmp_path / "fx"
    with site_a(PublisherKeys.load(keys / "site-a")) as (address, _):
        argv = [
            "record",
            "--source",
            address,
            "--frames",
            "3",
            "--out",
            str(out),
            "--keys",
            str(keys / "site-b"),
        ]
        assert main(argv) == 0
    assert main(["replay", "--fixture", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"recorded 1 source(s) into {out}"
    assert lines[1].startswith("lighting0: 3 lighting messages (") and lines[1].endswith(f"from {address}")


def test_a_recorded_message_that_does_not_decode_refuses_the_fixture(tmp_path):
    fx = write_lighting(tmp_path / "fx", [site_a_message(0), [b"{}"]], [1.0, 2.0])
    with pytest.raises(FixtureError, match=r"message 1 of lighting stream 'lighting0' does not decode \("):
        verify_fixture(fx)
    good = write_lighting(tmp_path / "good", site_a_messages(3), [1.0, 1.5, 2.0])
    assert verify_fixture(good) == [
        "lighting0: 3 lighting messages (2 lightings, 1 confirms), received over 1.0 s, from tcp://127.0.0.1:5556"
    ]


def test_recording_from_a_silent_address_fails_in_one_sentence_and_leaves_nothing(tmp_path):
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{unused.getsockname()[1]}"
    with pytest.raises(StationError) as refused:
        record([address], 2, tmp_path / "fx", lighting_timeout_s=1.0)
    assert str(refused.value) == (
        f"no lighting message came from {address} for 1 s (it is not reachable); is station publish "
        "running there, and do the keys match?"
    )
    assert list(tmp_path.iterdir()) == []


def test_site_b_takes_every_pass_of_a_looping_replay(tmp_path):
    """Without a new session per pass, Site B would refuse the second pass's sequences as old."""
    fx = write_lighting(tmp_path / "fx", site_a_messages(3), [1.0, 1.1, 1.2])
    stop, applied = threading.Event(), []
    with open_lighting(f"replay://{fx}?pace=0&loop=1", SitesSettings()) as source:
        worker = RemoteLightingWorker(
            source, Settings(), StageTimes(), Telemetry(), RunResult(), stop, applied.append
        )
        thread = threading.Thread(target=worker.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 4.0
        while len(applied) < 6 and time.monotonic() < deadline:
            time.sleep(0.01)
        stop.set()
        thread.join()
    report = worker.report()
    assert len(applied) >= 6 and report["pass"] >= 2
    assert report["rejected"]["sequence"] == 0 and report["duplicates"] == 0
    assert report["session"].startswith("s1-pass")
