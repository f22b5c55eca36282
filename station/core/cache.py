"""The station's on-disk cache: ``$STATION_CACHE_DIR`` where set, else ``$XDG_CACHE_HOME/station/``
(``~/.cache/station/`` by default).

What start-up spends longest on and depends only on its inputs is kept here between runs:
the OpenCL platform ranking (:mod:`station.kernels.device`) and the unwrap tables
(:mod:`station.probe.unwrap`, ~1 s of ray–sphere bisection per start). :func:`cached_arrays`
files arrays under a digest of every input they depend on, so a changed input is a different
entry and never a stale one; the :data:`KEEP` entries of a name used last are kept and older
ones removed, so the folder stays small however many geometries pass through it (the test
suite and the report make dozens). The cache is only ever a shortcut: an entry is written whole or
not at all (a temporary file renamed into place), and a missing, corrupt or unreadable entry,
or a folder that cannot be written, means the arrays are computed as if there were no cache
(with one debug log line), never a failure.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from station.core.atomic import atomic_path

__all__ = ["cache_dir", "cached_arrays", "load_arrays", "save_arrays"]

logger = logging.getLogger(__name__)

KEEP = 16
"""Entries kept per name: the ones used last (a 720×360 table is 2.3 MB)."""

_KEY = "__key__"
"""The entry's own key, stored beside its arrays and checked on load."""


def cache_dir() -> Path:
    """``$STATION_CACHE_DIR`` (a run's own cache, as the tests use), else ``$XDG_CACHE_HOME/station``,
    or ``~/.cache/station`` when both are unset or empty."""
    own = os.environ.get("STATION_CACHE_DIR")
    if own:
        return Path(own)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "station"


def _key_text(key: Mapping[str, object]) -> str:
    return json.dumps(key, sort_keys=True, separators=(",", ":"))


def _entry(name: str, key_text: str) -> Path:
    digest = hashlib.sha256(key_text.encode()).hexdigest()[:24]
    return cache_dir() / f"{name}-{digest}.npz"


def load_arrays(name: str, key: Mapping[str, object]) -> dict[str, np.ndarray] | None:
    """The arrays filed under ``name`` and ``key``, or None when there is no usable entry."""
    key_text = _key_text(key)
    path = _entry(name, key_text)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as entry:
            arrays = {field: entry[field] for field in entry.files}
        if str(arrays.pop(_KEY)) != key_text:
            raise ValueError("the entry was written for other inputs")
    except Exception as error:  # a corrupt or foreign entry is a miss, whatever went wrong
        logger.debug("cache entry %s is unusable (%s); computing it afresh", path, error)
        return None
    with contextlib.suppress(OSError):
        os.utime(path)  # used now: the last to be pruned
    return arrays


def save_arrays(name: str, key: Mapping[str, object], arrays: Mapping[str, np.ndarray]) -> None:
    """File ``arrays`` under ``name`` and ``key``, whole or not at all; a folder that cannot be
    written is logged (debug) and otherwise ignored."""
    key_text = _key_text(key)
    path = _entry(name, key_text)
    try:
        payload: dict[str, Any] = {**arrays, _KEY: np.array(key_text)}
        with atomic_path(path) as tmp, tmp.open("wb") as file:
            np.savez(file, **payload)
        _prune(name)
    except OSError as error:
        logger.debug("cannot write cache entry %s (%s); going on without it", path, error)


def _prune(name: str) -> None:
    """Remove all but the :data:`KEEP` entries of ``name`` used last."""
    entries = []
    for path in cache_dir().glob(f"{name}-*.npz"):
        try:
            entries.append((path.stat().st_mtime, path))
        except OSError:  # removed meanwhile by another process
            continue
    for _, path in sorted(entries, reverse=True)[KEEP:]:
        path.unlink(missing_ok=True)


def cached_arrays(
    name: str, key: Mapping[str, object], compute: Callable[[], dict[str, np.ndarray]]
) -> dict[str, np.ndarray]:
    """The arrays for ``key`` from the cache, or ``compute()``\\ d and filed there.

    ``key`` (JSON-serialisable) must hold every input the arrays depend on, with a version
    that changes whenever ``compute`` does.
    """
    arrays = load_arrays(name, key)
    if arrays is None:
        arrays = compute()
        save_arrays(name, key, arrays)
    return arrays
