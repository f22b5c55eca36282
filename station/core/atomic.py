"""Files written whole or not at all: a temporary name in the same folder, renamed into place
only once the write succeeded, removed when it did not.

Every writer of the station goes through :class:`atomic_path` (images, JSON, the on-disk
cache), so a reader never sees a half-written file and a full disk leaves none. A failed write
raises :class:`WriteError`, an OSError that names the file and, where the disk is full, says so:
a runtime failure (exit code 1), not bad input.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["FULL_DISK_BYTES", "WriteError", "atomic_path"]

FULL_DISK_BYTES = 1 << 20
"""Under this much free space a failed write is reported as a full disk."""


_UMASK = os.umask(0)
os.umask(_UMASK)
"""The process's umask, read once: reading it means setting it, which races with the files
wall's writer threads."""


class WriteError(OSError):
    """A file could not be written whole (a full disk, an I/O error): a runtime failure, exit
    code 1, not bad input; nothing is left under the file's name. The message is one sentence."""

    @classmethod
    def of(cls, what: str, path: str | os.PathLike, reason: str, tmp: Path) -> WriteError:
        """``cannot write {what} {path}: {why}``: a full disk where it is (the encoders name only
        a short write, or the temporary file ``tmp``), else ``reason`` with the file's own name."""
        try:
            free = shutil.disk_usage(tmp.parent).free
        except OSError:  # the folder itself went: say what the writer said
            free = FULL_DISK_BYTES
        if free < FULL_DISK_BYTES:
            why = f"the disk is full ({free} bytes free)"
        else:
            why = reason.replace(str(tmp), str(path)) or "a short write"
        return cls(f"cannot write {what} {path}: {why}")


class atomic_path:  # noqa: N801 - used like a function: `with atomic_path(p) as tmp:`
    """Context manager yielding a temporary sibling path that is renamed to ``path`` on success
    and removed on failure; an OSError on the temporary file (ENOSPC; a write's carries no
    file name) becomes a :class:`WriteError` that names ``path``."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{self.path.stem}.", suffix=self.path.suffix, dir=self.path.parent
        )
        os.close(fd)
        self.tmp = Path(name)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                os.chmod(self.tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
                os.replace(self.tmp, self.path)
                return
            except BaseException as error:
                self.tmp.unlink(missing_ok=True)
                if isinstance(error, OSError):
                    raise WriteError.of("file", self.path, error.strerror or str(error), self.tmp) from None
                raise
        self.tmp.unlink(missing_ok=True)
        if (
            isinstance(exc, OSError)
            and not isinstance(exc, WriteError)
            and exc.filename in (None, str(self.tmp))
        ):
            raise WriteError.of("file", self.path, exc.strerror or str(exc), self.tmp) from None
