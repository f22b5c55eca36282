"""Files and folders written whole or not at all: a temporary name in the same folder, renamed
into place only once the write succeeded, removed when it did not.

Every writer of the station goes through :class:`atomic_path` (images, JSON, the on-disk
cache), so a reader never sees a half-written file and a full disk leaves none. A folder of
files (a fixture, a rig folder, a set of keys) is filled inside :class:`atomic_folder`, so it
appears complete or not at all, Ctrl-C included. A failed write
raises :class:`WriteError`, an OSError that names the file and, where the disk is full, says so:
a runtime failure (exit code 1), not bad input.
"""

from __future__ import annotations

import os
import secrets
import shutil
import tempfile
from pathlib import Path

from station.core.errors import StationError

__all__ = ["FULL_DISK_BYTES", "WriteError", "atomic_folder", "atomic_path"]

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


class atomic_folder:  # noqa: N801 - used like a function: `with atomic_folder(p) as work:`
    """Context manager yielding a hidden sibling folder to fill (``.NAME.XXXXXXXX``), renamed to
    ``path`` when the block succeeds and removed on any exception, Ctrl-C included.

    An existing ``path`` is refused before anything is made, with the :class:`StationError`
    ``{path} already exists; {advice}``, unless ``overwrite``: then the old one is set aside
    (``.NAME.old.XXXXXXXX``), the new one renamed into place and the old one removed after, or
    put back if the new one never arrived. ``mode`` is the new folder's (``0o700`` for secrets).
    Errors pass through unchanged: the folder's writers name their own files."""

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        overwrite: bool = False,
        mode: int = 0o755,
        advice: str = "choose a new folder",
    ) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.mode = mode
        self.advice = advice
        self._old: Path | None = None

    def __enter__(self) -> Path:
        if os.path.lexists(self.path) and not self.overwrite:
            raise StationError(f"{self.path} already exists; {self.advice}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # The name is chosen before the folder exists, so an interruption at any instruction
        # after the mkdir still knows what to remove.
        self.tmp = self.path.parent / f".{self.path.name}.{secrets.token_hex(4)}"
        try:
            self.tmp.mkdir(mode=self.mode)
        except OSError:
            raise  # nothing was made, so there is nothing to remove
        except BaseException:  # interrupted as the folder was made: it is ours
            shutil.rmtree(self.tmp, ignore_errors=True)
            raise
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                if self.overwrite and os.path.lexists(self.path):
                    self._old = self.path.parent / f".{self.path.name}.old.{secrets.token_hex(4)}"
                    self.path.rename(self._old)
                self.tmp.rename(self.path)
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)  # gone already once renamed
            old, self._old = self._old, None
            if old is not None and os.path.lexists(old):
                if os.path.lexists(self.path):
                    _remove(old)
                else:  # the new folder never arrived: the old one goes back
                    old.rename(self.path)


def _remove(path: Path) -> None:
    """Remove a folder with what it holds, or a file or link (never a link's target)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
