"""Which addresses a site may use without keys, and the keys ``station keys`` makes: one folder
per site, secrets readable by their owner only, an allow list Site A reads again."""

from __future__ import annotations

import re
import stat

import pytest
import zmq.auth

from station.core.errors import StationError
from station.loop.sites.endpoints import check_endpoint, is_loopback
from station.loop.sites.keys import PublisherKeys, SubscriberKeys, add_subscriber, make_keys

LOOPBACK = [
    "tcp://127.0.0.1:5556",
    "tcp://127.0.0.2:5556",
    "tcp://localhost:5556",
    "tcp://[::1]:5556",
    "ipc:///tmp/station-lighting",
]


@pytest.mark.parametrize("role", ["bind", "connect"])
@pytest.mark.parametrize("endpoint", LOOPBACK)
def test_loopback_and_ipc_need_no_keys(endpoint, role):
    assert check_endpoint(endpoint, role=role, keys=False) == endpoint


@pytest.mark.parametrize(
    "endpoint, role",
    [
        ("tcp://*:5556", "bind"),
        ("tcp://0.0.0.0:5556", "bind"),
        ("tcp://10.0.0.1:5556", "bind"),
        ("tcp://10.0.0.1:5556", "connect"),
        ("tcp://[2001:db8::1]:5556", "connect"),
        ("tcp://site-a.example.org:5556", "connect"),
        ("tcp://eth0:5556", "bind"),
    ],
)
def test_an_address_off_this_machine_needs_keys(endpoint, role):
    with pytest.raises(StationError, match="station keys") as refused:
        check_endpoint(endpoint, role=role, keys=False)
    assert endpoint in str(refused.value)
    assert check_endpoint(endpoint, role=role, keys=True) == endpoint


def test_the_system_may_pick_the_port_site_a_binds():
    """``tcp://HOST:0`` binds a free port (the publisher's ``address`` says which)."""
    assert check_endpoint("tcp://127.0.0.1:0", role="bind", keys=False) == "tcp://127.0.0.1:0"
    with pytest.raises(StationError, match="port 0"):
        check_endpoint("tcp://127.0.0.1:0", role="connect", keys=False)


@pytest.mark.parametrize(
    "endpoint, role",
    [
        ("", "bind"),
        ("127.0.0.1:5556", "connect"),
        ("tcp://127.0.0.1", "connect"),
        ("tcp://127.0.0.1:", "connect"),
        ("tcp://127.0.0.1:port", "connect"),
        ("tcp://127.0.0.1:65536", "bind"),
        ("tcp://127.0.0.1:5556/x", "connect"),
        ("tcp://::1:5556", "connect"),
        ("udp://127.0.0.1:5556", "connect"),
        ("ipc://", "bind"),
        ("tcp://*:5556", "connect"),
    ],
)
def test_a_malformed_endpoint_is_refused_in_a_sentence_naming_it(endpoint, role):
    with pytest.raises(StationError) as refused:
        check_endpoint(endpoint, role=role, keys=True)
    assert repr(endpoint) in str(refused.value)
    assert ("--bind" if role == "bind" else "--lighting") in str(refused.value)


def test_is_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("127.255.0.9") and is_loopback("[::1]")
    assert is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("10.0.0.1") and not is_loopback("*") and not is_loopback("example.org")
    assert not is_loopback("0.0.0.0")


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_station_keys_writes_one_folder_per_site(tmp_path):
    out = make_keys(tmp_path / "keys")
    assert out == tmp_path / "keys"
    for name in (
        "site-a/publisher.key_secret",
        "site-a/publisher.key",
        "site-a/subscribers/site-b.key",
        "site-b/subscriber.key_secret",
        "site-b/subscriber.key",
        "site-b/publisher.key",
    ):
        assert (out / name).is_file(), name
    assert not (out / "site-b" / "publisher.key_secret").exists()
    assert not list((out / "site-a").glob("subscriber.key*"))
    assert sorted(path.name for path in tmp_path.iterdir()) == ["keys"]  # no partial folder left
    assert _mode(out / "site-a" / "publisher.key_secret") == 0o600
    assert _mode(out / "site-b" / "subscriber.key_secret") == 0o600
    assert _mode(out / "site-a" / "publisher.key") & 0o044 == 0o044
    publisher, subscriber = PublisherKeys.load(out / "site-a"), SubscriberKeys.load(out / "site-b")
    assert subscriber.publisher == publisher.public
    assert publisher.allowed() == {subscriber.public}
    assert publisher.public != subscriber.public and publisher.secret and subscriber.secret


def test_station_keys_names_each_site_b(tmp_path):
    out = make_keys(tmp_path / "keys", ("wall-1", "wall-2"))
    publisher = PublisherKeys.load(out / "site-a")
    walls = [SubscriberKeys.load(out / name) for name in ("wall-1", "wall-2")]
    assert publisher.allowed() == {wall.public for wall in walls}
    assert {wall.publisher for wall in walls} == {publisher.public}


def test_station_keys_never_overwrites_a_folder(tmp_path):
    (tmp_path / "keys").mkdir()
    with pytest.raises(StationError, match="already exists"):
        make_keys(tmp_path / "keys")
    assert not list((tmp_path / "keys").iterdir())
    out = make_keys(tmp_path / "other")
    secret = (out / "site-a" / "publisher.key_secret").read_bytes()
    with pytest.raises(StationError, match="already exists"):
        make_keys(out)
    assert (out / "site-a" / "publisher.key_secret").read_bytes() == secret


def test_a_new_site_b_is_added_to_the_allow_list(tmp_path):
    out = make_keys(tmp_path / "keys")
    publisher = PublisherKeys.load(out / "site-a")
    before = publisher.allowed()
    folder = add_subscriber(out, "site-c")
    assert folder == out / "site-c"
    added = SubscriberKeys.load(folder)
    assert added.publisher == publisher.public
    assert (out / "site-a" / "subscribers" / "site-c.key").is_file()
    assert _mode(folder / "subscriber.key_secret") == 0o600
    assert publisher.allowed() == {*before, added.public}  # read again: no restart
    with pytest.raises(StationError, match="already exists"):
        add_subscriber(out, "site-c")
    with pytest.raises(StationError, match="no keys"):
        add_subscriber(tmp_path / "elsewhere", "site-d")


@pytest.mark.parametrize("name", ["", "site-a", "../x", "a/b", ".hidden", "-dash", "x" * 65, "a b"])
def test_a_site_b_needs_a_plain_name(tmp_path, name):
    with pytest.raises(StationError, match="cannot name a Site B"):
        make_keys(tmp_path / "keys", (name,))
    assert not (tmp_path / "keys").exists()
    out = make_keys(tmp_path / "good")
    with pytest.raises(StationError, match="cannot name a Site B"):
        add_subscriber(out, name)


def test_keys_need_one_site_b_each_of_its_own_name(tmp_path):
    with pytest.raises(StationError, match="at least one"):
        make_keys(tmp_path / "keys", ())
    with pytest.raises(StationError, match="its own name"):
        make_keys(tmp_path / "keys", ("b", "b"))


def test_a_stray_file_on_the_allow_list_is_no_key(tmp_path):
    out = make_keys(tmp_path / "keys")
    (out / "site-a" / "subscribers" / "junk.key").write_text("not a certificate\n")
    publisher = PublisherKeys.load(out / "site-a")
    assert publisher.allowed() == {SubscriberKeys.load(out / "site-b").public}


def test_a_wrong_key_folder_is_refused_in_a_sentence(tmp_path):
    out = make_keys(tmp_path / "keys")
    with pytest.raises(StationError, match=r"no readable publisher.key_secret.*station keys"):
        PublisherKeys.load(out / "site-b")
    with pytest.raises(StationError, match=r"no readable subscriber.key_secret.*station keys"):
        SubscriberKeys.load(out / "site-a")
    with pytest.raises(StationError, match="key folder"):
        PublisherKeys.load(tmp_path / "missing")
    with pytest.raises(StationError, match="key folder"):
        SubscriberKeys.load(tmp_path / "missing")
    with pytest.raises(StationError, match="key folder"):
        SubscriberKeys.load(out / "site-b" / "subscriber.key")


def test_a_folder_without_its_other_half_is_refused(tmp_path):
    out = make_keys(tmp_path / "keys")
    (out / "site-b" / "publisher.key").unlink()
    with pytest.raises(StationError, match=r"publisher\.key, Site A's public key"):
        SubscriberKeys.load(out / "site-b")
    for path in (out / "site-a" / "subscribers").iterdir():
        path.unlink()
    (out / "site-a" / "subscribers").rmdir()
    with pytest.raises(StationError, match="allow list"):
        PublisherKeys.load(out / "site-a")


def test_a_public_key_in_place_of_the_secret_is_refused(tmp_path):
    out = make_keys(tmp_path / "keys")
    secret = out / "site-a" / "publisher.key_secret"
    secret.write_bytes((out / "site-a" / "publisher.key").read_bytes())
    assert zmq.auth.load_certificate(secret)[1] is None
    with pytest.raises(StationError, match="no valid secret CURVE key"):
        PublisherKeys.load(out / "site-a")


def test_a_truncated_key_is_refused_in_one_sentence_not_by_libzmq(tmp_path):
    """A secret cut short loads as a certificate, and libzmq would refuse it only at the socket,
    with a bare "Invalid argument" (exit 1) and the authenticator's thread left running."""
    out = make_keys(tmp_path / "keys")
    secret = out / "site-a" / "publisher.key_secret"
    text = secret.read_text()
    secret.write_text(re.sub(r'secret-key = "(.{35}).{5}"', r'secret-key = "\1"', text))
    with pytest.raises(StationError, match="no valid secret CURVE key"):
        PublisherKeys.load(out / "site-a")


def test_an_address_with_a_newline_or_a_space_is_refused():
    for text in ("tcp://127.0.0.1:5556\n", "tcp://a b:5556", "ipc://a\nb"):
        with pytest.raises(StationError, match="not a ZeroMQ address"):
            check_endpoint(text, role="connect", keys=True)


def test_adding_a_site_b_whose_key_is_already_allowed_is_refused(tmp_path):
    """Its folder may have been moved away after it was copied: the allow list still holds its
    key, and replacing it would lock that Site B out."""
    out = make_keys(tmp_path / "keys")
    (out / "site-b").rename(tmp_path / "copied-away")
    with pytest.raises(StationError, match="already"):
        add_subscriber(out, "site-b")
