"""CURVE key pairs for the two sites: made by ``station keys``, loaded by ``--keys DIR``.

``station keys --out DIR`` writes one folder per site, each holding exactly what that site
needs, to be copied there:

    DIR/site-a/publisher.key_secret      Site A's pair (the secret never leaves Site A)
    DIR/site-a/subscribers/site-b.key    the allow list: the public key of each Site B
    DIR/site-b/subscriber.key_secret     a Site B's pair
    DIR/site-b/publisher.key             the only publisher that Site B accepts

``--add NAME`` adds one more Site B to an existing DIR (its folder, and its key on Site A's
allow list, which Site A reads at every new connection, so no restart is needed). Secret files
are written readable by their owner only. The files are pyzmq's certificate format
(:mod:`zmq.auth`).
"""

from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import zmq.auth
from zmq.utils import z85

from station.core.atomic import atomic_folder
from station.core.errors import StationError

__all__ = ["PublisherKeys", "SubscriberKeys", "add_subscriber", "make_keys"]

PUBLISHER = "publisher"
SUBSCRIBER = "subscriber"
ALLOW_LIST = "subscribers"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


@dataclass(frozen=True)
class PublisherKeys:
    """Site A's key pair and the folder of the subscribers' public keys it accepts."""

    public: bytes
    secret: bytes
    allow_list: Path

    @classmethod
    def load(cls, folder: str | Path) -> PublisherKeys:
        folder = Path(folder)
        public, secret = _pair(folder, PUBLISHER, "Site A (station publish)")
        allow = folder / ALLOW_LIST
        if not allow.is_dir():
            raise StationError(f"key folder {folder} has no {ALLOW_LIST}/ allow list of Site B keys")
        return cls(public, secret, allow)

    def allowed(self) -> set[bytes]:
        """The public keys on the allow list now (read again at every new connection)."""
        keys = set()
        for path in sorted(self.allow_list.glob("*.key")):
            try:
                keys.add(_public(path, f"{path} is not a readable public key"))
            except StationError:
                continue  # a stray file is not a key; the connection it was meant for is refused
        return keys


@dataclass(frozen=True)
class SubscriberKeys:
    """A Site B's key pair and the public key of the one publisher it accepts."""

    public: bytes
    secret: bytes
    publisher: bytes

    @classmethod
    def load(cls, folder: str | Path) -> SubscriberKeys:
        folder = Path(folder)
        public, secret = _pair(folder, SUBSCRIBER, "Site B (station run --lighting)")
        path = folder / f"{PUBLISHER}.key"
        publisher = _public(path, f"key folder {folder} has no readable {path.name}, Site A's public key")
        return cls(public, secret, publisher)


def make_keys(out: str | Path, subscribers: tuple[str, ...] = ("site-b",)) -> Path:
    """Write a new set of keys for one Site A and ``subscribers`` Site Bs to ``out`` (which
    must not exist: keys are never overwritten, since the other sites hold their halves)."""
    out = Path(out)
    advice = "keys are never overwritten (add a Site B with --add NAME)"
    if out.exists():
        raise StationError(f"{out} already exists; {advice}")
    names = _names(subscribers)
    with atomic_folder(out, mode=0o700, advice=advice) as work:
        site_a = work / "site-a"
        site_a.mkdir(mode=0o700)
        (site_a / ALLOW_LIST).mkdir(mode=0o700)
        _create(site_a, PUBLISHER)
        for name in names:
            _add(work, name)
    return out


def add_subscriber(out: str | Path, name: str) -> Path:
    """Add a Site B called ``name`` to the keys in ``out``; the folder to copy to it."""
    out = Path(out)
    (name,) = _names((name,))
    if not (out / "site-a" / f"{PUBLISHER}.key").is_file():
        raise StationError(f"{out} holds no keys from station keys (no site-a/{PUBLISHER}.key)")
    if (out / name).exists() or (out / "site-a" / ALLOW_LIST / f"{name}.key").exists():
        raise StationError(
            f"{out / name} or its key on Site A's allow list already exists; "
            "pick another name for the new Site B"
        )
    return _add(out, name)


def _add(out: Path, name: str) -> Path:
    folder = out / name
    folder.mkdir(mode=0o700)
    public_file = _create(folder, SUBSCRIBER)
    shutil.copyfile(public_file, out / "site-a" / ALLOW_LIST / f"{name}.key")
    shutil.copyfile(out / "site-a" / f"{PUBLISHER}.key", folder / f"{PUBLISHER}.key")
    return folder


def _create(folder: Path, name: str) -> Path:
    """One key pair in ``folder``; the secret readable by its owner only."""
    old = os.umask(0o077)
    try:
        public_file, _ = zmq.auth.create_certificates(folder, name)
    finally:
        os.umask(old)
    os.chmod(public_file, 0o644)
    return Path(public_file)


def _pair(folder: Path, name: str, who: str) -> tuple[bytes, bytes]:
    path = folder / f"{name}.key_secret"
    try:
        public, secret = zmq.auth.load_certificate(path)
    except (OSError, ValueError, IndexError):
        raise StationError(
            f"key folder {folder} has no readable {path.name}; {who} takes the folder station keys "
            "made for it"
        ) from None
    return _key(public, path, "public"), _key(secret, path, "secret")


def _public(path: Path, unreadable: str) -> bytes:
    """The public key in the certificate ``path``, or the sentence ``unreadable``."""
    try:
        public, _ = zmq.auth.load_certificate(path)
    except (OSError, ValueError, IndexError):  # IndexError: a key line without '='
        raise StationError(unreadable) from None
    return _key(public, path, "public")


def _key(value: bytes | None, path: Path, what: str) -> bytes:
    """``value`` when it is a CURVE key (40 Z85 characters for 32 bytes); else one sentence
    (libzmq would refuse it with a bare "Invalid argument")."""
    try:
        if value is not None and len(value) == 40 and len(z85.decode(value)) == 32:
            return value
    except (KeyError, ValueError, TypeError):
        pass
    raise StationError(f"{path} holds no valid {what} CURVE key; make the keys again with station keys")


def _names(names: tuple[str, ...]) -> tuple[str, ...]:
    if not names:
        raise StationError("keys need at least one Site B")
    for name in names:
        if not _NAME.match(name) or name == "site-a":
            raise StationError(
                f"{name!r} cannot name a Site B: use letters, digits, '.', '_' or '-' (not site-a)"
            )
    if len(set(names)) != len(names):
        raise StationError("each Site B needs its own name")
    return names
