"""Site A's publisher and Site B's subscriber in one process: frames arrive bit for bit, a late
joiner gets the last lighting, CURVE lets in only the keys on each side's list, and a message
over ``max_message_bytes`` never arrives while later ones do."""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.lighting_decode import decode, header_kind
from station.core.lighting_message import MessageError, Origin, encode_confirm, encode_lighting
from station.core.lightset import LightSet
from station.core.products import EnvironmentMap, Lighting
from station.loop.settings import SitesSettings
from station.loop.sites.keys import PublisherKeys, SubscriberKeys, add_subscriber, make_keys
from station.loop.sites.publisher import LightingPublisher
from station.loop.sites.subscriber import LightingSubscriber

ANY_PORT = "tcp://127.0.0.1:0"
QUICK = SitesSettings(heartbeat_s=0.2, heartbeat_timeout_s=0.6)


def _message(sequence: int, height: int = 8, *, maps_dtype: str = "float16") -> list[Any]:
    rng = np.random.default_rng(sequence)
    radiance = rng.uniform(0.0, 2.0, (height, 2 * height, 3)).astype(np.float32)
    env = EnvironmentMap(
        radiance, np.ones((height, 2 * height), bool), latlong_solid_angles(2 * height, height), sequence
    )
    lights = LightSet(np.array([[0.0, 1.0, 0.0]]), np.ones((1, 3)), np.full(1, 0.1), sequence=sequence)
    lighting = Lighting(hdr=None, env=env, lights=lights)
    return encode_lighting(lighting, _origin(sequence), maps_dtype=maps_dtype)


def _origin(sequence: int) -> Origin:
    return Origin("site-a", "session-1", sequence, 1.7e9 + sequence)


def _bytes(frames: list[Any]) -> list[bytes]:
    return [bytes(memoryview(frame)) for frame in frames]


def _received(subscriber: LightingSubscriber, within_s: float = 2.0, count: int = 1) -> list[list[bytes]]:
    """The messages that came within ``within_s`` (stopping at ``count``), as bytes."""
    messages: list[list[bytes]] = []
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline and len(messages) < count:
        messages.extend([frame.bytes for frame in message] for message in subscriber.receive(0.05))
    return messages


def _until(subscriber: LightingSubscriber, done: Callable[[], bool], within_s: float = 2.0) -> list:
    """Receive until ``done()`` (or ``within_s``); the messages that came meanwhile."""
    messages = []
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline and not done():
        messages.extend(subscriber.receive(0.05))
    return messages


@pytest.fixture
def keys(tmp_path) -> tuple[PublisherKeys, SubscriberKeys]:
    out = make_keys(tmp_path / "keys")
    return PublisherKeys.load(out / "site-a"), SubscriberKeys.load(out / "site-b")


@pytest.fixture
def other_keys(tmp_path) -> tuple[PublisherKeys, SubscriberKeys]:
    """Keys of another Site A and its Site B."""
    out = make_keys(tmp_path / "other")
    return PublisherKeys.load(out / "site-a"), SubscriberKeys.load(out / "site-b")


def test_the_publisher_says_the_port_the_system_picked():
    with LightingPublisher(ANY_PORT) as publisher:
        address = publisher.address
        assert address.startswith("tcp://127.0.0.1:") and not address.endswith(":0")


def test_a_lighting_arrives_bit_for_bit():
    sent = _message(1)
    with LightingPublisher(ANY_PORT, QUICK) as publisher, LightingSubscriber(publisher.address, QUICK) as sub:
        _until(sub, lambda: sub.connected)
        publisher.publish(sent)
        (got, *_) = _received(sub)
    assert got == _bytes(sent)
    assert publisher.stats.sent >= 1 and publisher.stats.bytes_sent >= sum(map(len, got))


def test_a_late_joiner_gets_the_last_lighting():
    with LightingPublisher(ANY_PORT, QUICK) as publisher:
        publisher.publish(_message(1))
        publisher.publish(_message(2))
        with LightingSubscriber(publisher.address, QUICK) as subscriber:
            (got, *_) = _received(subscriber)
        assert got == _bytes(_message(2))
        assert publisher.stats.snapshots >= 1


def test_a_confirm_is_not_what_a_late_joiner_gets():
    lighting = _message(3)
    with LightingPublisher(ANY_PORT, QUICK) as publisher:
        publisher.publish(lighting)
        publisher.publish(encode_confirm(_origin(3)), keep=False)
        with LightingSubscriber(publisher.address, QUICK) as subscriber:
            got = _received(subscriber)
            got += _received(subscriber, within_s=0.3, count=10)
    assert got and got[0] == _bytes(lighting)
    assert {header_kind(message[0]) for message in got} == {"lighting"}


def test_a_lighting_followed_at_once_by_its_confirm_reaches_a_connected_site_b(monkeypatch):
    """A confirm published while its lighting still waits to go out must not take its place:
    a connected Site B would be left with the older lighting and a confirm it cannot place."""
    with LightingPublisher(ANY_PORT, QUICK) as publisher:
        publisher.publish(_message(1))
        with LightingSubscriber(publisher.address, QUICK) as subscriber:
            assert _received(subscriber)  # the snapshot: this Site B's subscription is in
            lighting = _message(2)
            wake = publisher._wakeup.set
            with monkeypatch.context() as patch:  # the publisher's thread wakes after both calls
                patch.setattr(publisher._wakeup, "set", lambda: None)
                publisher.publish(lighting)
                publisher.publish(encode_confirm(_origin(2)), keep=False)
            wake()
            got = _received(subscriber, within_s=0.5, count=10)
    assert _bytes(lighting) in got


def test_the_lighting_arrives_over_curve_with_the_keys_station_keys_made(keys):
    publisher_keys, subscriber_keys = keys
    sent = _message(4)
    with LightingPublisher(ANY_PORT, QUICK, publisher_keys) as publisher:
        publisher.publish(sent)
        with LightingSubscriber(publisher.address, QUICK, subscriber_keys) as subscriber:
            got = _received(subscriber)
            assert subscriber.connected and subscriber.state.refused == 0
    assert got and got[0] == _bytes(sent)
    assert publisher.stats.refused == 0


def test_a_site_b_whose_key_is_not_on_the_allow_list_gets_nothing(keys, other_keys, caplog):
    publisher_keys, subscriber_keys = keys
    stranger = other_keys[1]
    forged = SubscriberKeys(stranger.public, stranger.secret, subscriber_keys.publisher)
    caplog.set_level(logging.WARNING)
    with LightingPublisher(ANY_PORT, QUICK, publisher_keys) as publisher:
        publisher.publish(_message(5))
        with LightingSubscriber(publisher.address, QUICK, forged) as subscriber:
            got = _until(subscriber, lambda: publisher.stats.refused > 0 and subscriber.state.refused > 0)
            got += _received(subscriber, within_s=0.3)
            assert not subscriber.connected and subscriber.state.refused > 0
    assert got == []
    assert publisher.stats.refused > 0
    assert stranger.public.decode() in publisher.stats.refused_keys
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any("not on the allow list" in text and stranger.public.decode() in text for text in warnings)


def test_a_site_b_holding_another_publisher_key_reads_nothing(keys, other_keys):
    publisher_keys, subscriber_keys = keys
    wrong = SubscriberKeys(subscriber_keys.public, subscriber_keys.secret, other_keys[0].public)
    with LightingPublisher(ANY_PORT, QUICK, publisher_keys) as publisher:
        publisher.publish(_message(6))
        with LightingSubscriber(publisher.address, QUICK, wrong) as subscriber:
            got = _until(subscriber, lambda: subscriber.state.refused > 0)
            got += _received(subscriber, within_s=0.3)
            assert subscriber.state.refused > 0 and not subscriber.connected
            assert subscriber.report()["refused"] == subscriber.state.refused
    assert got == []


def test_a_site_b_put_on_the_allow_list_later_gets_in_without_a_restart(tmp_path):
    """keys.py: the allow list is read again at every new connection, so a refused Site B that
    goes on redialling gets in once its key is listed (no restart of either site)."""
    out = make_keys(tmp_path / "keys")
    folder = add_subscriber(out, "late")
    listed = out / "site-a" / "subscribers" / "late.key"
    aside = tmp_path / "late.key"
    shutil.move(listed, aside)
    sent = _message(7)
    with LightingPublisher(ANY_PORT, QUICK, PublisherKeys.load(out / "site-a")) as publisher:
        publisher.publish(sent)
        with LightingSubscriber(publisher.address, QUICK, SubscriberKeys.load(folder)) as subscriber:
            assert _until(subscriber, lambda: subscriber.state.refused > 0) == []
            assert subscriber.state.refused > 0
            shutil.move(aside, listed)
            got = _received(subscriber, within_s=2.5)
    assert got and got[0] == _bytes(sent)


def test_a_site_b_without_keys_gets_nothing_from_a_curve_publisher(keys):
    publisher_keys, _ = keys
    with LightingPublisher(ANY_PORT, QUICK, publisher_keys) as publisher:
        publisher.publish(_message(7))
        with LightingSubscriber(publisher.address, QUICK) as subscriber:
            got = _until(subscriber, lambda: publisher.stats.refused > 0)
            got += _received(subscriber, within_s=0.3)
    assert got == [] and publisher.stats.refused > 0


def test_a_frame_over_twice_max_message_bytes_never_arrives_and_later_ones_do():
    small = SitesSettings(heartbeat_s=0.2, heartbeat_timeout_s=0.6, max_message_bytes=4096)
    large = _message(8, height=32, maps_dtype="float32")  # a 24 kB environment frame
    later = _message(9)
    assert max(memoryview(frame).nbytes for frame in large) > 2 * 4096
    assert max(memoryview(frame).nbytes for frame in later) <= 4096
    with LightingPublisher(ANY_PORT, QUICK) as publisher, LightingSubscriber(publisher.address, small) as sub:
        _until(sub, lambda: sub.connected)
        assert sub.connected
        publisher.publish(large)
        got = _until(sub, lambda: sub.state.disconnects > 0)
        assert got == [] and sub.state.disconnects > 0  # libzmq dropped the connection (MAXMSGSIZE)
        publisher.publish(later)
        got = _received(sub, within_s=2.5)  # a redial after at most 1 s
    assert got and got[0] == _bytes(later)
    assert sub.state.connects >= 2


def test_a_message_a_little_over_max_message_bytes_reaches_the_decode_to_be_counted():
    """Under libzmq's frame limit (twice the message limit) the message arrives, and the
    decode refuses it by its size, so Site B counts and warns of it."""
    settings = SitesSettings(max_message_bytes=16 * 1024)
    message = _message(8, height=40)  # float16: a 19 kB environment frame, 23 kB in all
    assert 16 * 1024 < sum(memoryview(frame).nbytes for frame in message) < 2 * 16 * 1024
    with LightingPublisher(ANY_PORT, QUICK) as publisher:
        sub = LightingSubscriber(publisher.address, settings)
        _until(sub, lambda: sub.connected)
        publisher.publish(message)
        got = _received(sub, within_s=2.5)
        sub.close()
    assert got and got[0] == _bytes(message)
    with pytest.raises(MessageError) as refused:
        decode(got[0], settings.max_message_bytes)
    assert refused.value.reason == "size"


def _wait(done: Callable[[], bool], within_s: float = 3.0) -> bool:
    deadline = time.monotonic() + within_s
    while not done() and time.monotonic() < deadline:
        time.sleep(0.02)
    return done()


def test_a_site_b_that_does_not_read_for_longer_than_the_heartbeat_timeout_keeps_its_connection():
    """With libzmq's queue full and unread, the heartbeats go unseen, the connection drops and
    libzmq 4.3.5 aborts the process (zeromq/libzmq#3937): the reader thread reads on."""
    with LightingPublisher(ANY_PORT, QUICK) as publisher, LightingSubscriber(publisher.address, QUICK) as sub:
        assert _wait(lambda: sub.connected)
        for sequence in range(1, 31):  # 3 s of lightings, 5 heartbeat timeouts, none of them taken
            publisher.publish(_message(sequence))
            time.sleep(0.1)
        got = sub.receive(0.5)
        assert sub.connected and sub.state.disconnects == 0 and sub.state.connects == 1
    sequences = [json.loads(message[0].bytes)["sequence"] for message in got]
    assert sequences[-1] == 30 and len(sequences) <= 2  # the newest, and the one before it
    assert sub.state.backlog_dropped >= 28


def test_a_site_b_holding_another_publisher_key_redials_backing_off_not_ten_times_a_second(keys, other_keys):
    """Site A drops the handshake, and libzmq would redial every 0.1 s for ever (each TCP connect
    succeeds): the subscriber takes the redials over, after 1, 2, 4 s."""
    publisher_keys, _ = keys
    _, stranger = other_keys
    with LightingPublisher(ANY_PORT, QUICK, publisher_keys) as publisher:
        publisher.publish(_message(1))
        with LightingSubscriber(publisher.address, QUICK, stranger) as sub:
            time.sleep(4.0)
            assert sub.state.refused <= 4 and not sub.connected


def test_a_stray_file_on_the_allow_list_does_not_stop_site_a_authenticating(tmp_path):
    out = make_keys(tmp_path / "keys")
    (out / "site-a" / "subscribers" / "junk.key").write_text("public-key\n")  # no '=': pyzmq IndexError
    publisher_keys, subscriber_keys = PublisherKeys.load(out / "site-a"), SubscriberKeys.load(out / "site-b")
    with LightingPublisher(ANY_PORT, QUICK, publisher_keys) as publisher:
        publisher.publish(_message(1))
        with LightingSubscriber(publisher.address, QUICK, subscriber_keys) as sub:
            assert _received(sub) and sub.connected


def test_a_closed_subscriber_can_be_closed_again_and_asked_for_nothing(tmp_path):
    """close() twice, a snapshot asked for after it (a lighting thread late to stop) and a
    receive after it neither raise nor leak the wake-up pipe."""
    before = len(os.listdir("/proc/self/fd"))
    for _ in range(5):
        sub = LightingSubscriber(ANY_PORT.replace(":0", ":9"), QUICK)
        sub.close()
        sub.close()
        sub.request_snapshot()
        assert sub.receive(0.01) == []
    assert len(os.listdir("/proc/self/fd")) <= before + 1
