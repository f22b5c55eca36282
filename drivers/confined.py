"""Files opened strictly inside a folder: the guard every name from a fixture's manifest passes.

A name read from an untrusted file must stay inside its folder. It must be a relative POSIX
path of plain parts: not absolute, no ``..``, ``.`` or empty part, no backslash or NUL
(:func:`name_problem`, a check on the text alone). Then each part is opened with
``O_NOFOLLOW`` relative to the folder opened before it (``openat``), so the kernel refuses a
symbolic link anywhere on the way, to a file or to a folder, and nothing outside is ever
touched. A refusal therefore says nothing about what lies outside (no size or existence
oracle): the reason names the entry, never the file a link points at.

Hard links are not detected (a hard link needs write access beside the file it links).
"""

from __future__ import annotations

import errno
import hashlib
import os
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["Refused", "digest_inside", "name_problem", "size_inside"]

_CHUNK = 1 << 20
_DIRECTORY = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC
_FILE = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC  # a FIFO must not block the open


class Refused(Exception):  # noqa: N818 - a verdict on a name, not a failure of this module
    """A name that cannot be read inside the folder; ``reason`` completes "entry NAME …"."""

    def __init__(self, reason: str, *, missing: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.missing = missing


def name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a file inside a folder (a phrase), or None when it can."""
    if not isinstance(name, str) or not name:
        return "is not a file name"
    if "\\" in name or "\0" in name:
        return "holds a backslash or a NUL"
    if name.startswith("/"):
        return "is an absolute path, and a fixture's files must lie inside its folder"
    parts = name.split("/")
    if ".." in parts:
        return "leaves the fixture folder ('..'), and a fixture's files must lie inside it"
    if any(part in ("", ".") for part in parts):
        return "is not a plain relative path (it has an empty or '.' part)"
    return None


@contextmanager
def _opened(root: Path, name: str) -> Iterator[int]:
    """A descriptor of the regular file ``name`` inside ``root``, or :class:`Refused`."""
    problem = name_problem(name)
    if problem is not None:
        raise Refused(problem)
    *folders, leaf = name.split("/")
    opened = [os.open(root, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)]
    try:
        for part, flags in [*((folder, _DIRECTORY) for folder in folders), (leaf, _FILE)]:
            try:
                opened.append(os.open(part, flags, dir_fd=opened[-1]))
            except OSError as exc:
                raise _refusal(exc, _is_link(part, opened[-1])) from None
    except BaseException:
        for fd in opened:
            os.close(fd)
        raise
    try:
        if not stat.S_ISREG(os.fstat(opened[-1]).st_mode):
            raise Refused("is not a regular file")
        yield opened[-1]
    finally:
        for fd in opened:
            os.close(fd)


def _is_link(part: str, folder: int) -> bool:
    """Whether ``part`` of ``folder`` is a symbolic link (the link itself, never its target)."""
    try:
        return stat.S_ISLNK(os.stat(part, dir_fd=folder, follow_symlinks=False).st_mode)
    except OSError:
        return False


def _refusal(exc: OSError, link: bool) -> Refused:
    """The refusal for a part that would not open (``O_DIRECTORY`` on a link gives ENOTDIR)."""
    if link or exc.errno == errno.ELOOP:
        return Refused(
            "is a symbolic link or goes through one, and a fixture's files must lie inside its folder"
        )
    if exc.errno in (errno.ENOENT, errno.ENOTDIR):
        return Refused("is missing", missing=True)
    if exc.errno == errno.EACCES:
        return Refused("cannot be read (permission denied)")
    return Refused(f"cannot be opened ({exc.strerror})")


def size_inside(root: Path, name: str) -> int:
    """The size in bytes of the regular file ``name`` inside ``root``."""
    with _opened(root, name) as fd:
        return os.fstat(fd).st_size


def digest_inside(root: Path, name: str, limit: int) -> tuple[int, str]:
    """``(bytes read, SHA-256 hex)`` of the file ``name`` inside ``root``, reading at most
    ``limit`` bytes (a file longer than expected is caught without reading all of it)."""
    digest = hashlib.sha256()
    size = 0
    with _opened(root, name) as fd:
        while size < limit:
            chunk = os.read(fd, min(_CHUNK, limit - size))
            if not chunk:
                break
            digest.update(chunk)
            size += len(chunk)
    return size, digest.hexdigest()
