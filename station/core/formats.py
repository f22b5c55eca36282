"""Versioned JSON files: calibrations, light sets, fixture manifests.

Each file is one JSON object with a ``format`` name and a ``version`` beside its own fields.
:func:`save_versioned` writes it whole or not at all; :func:`load_versioned` hands back the
fields only when the file is there, is JSON, and names the expected format and version, and
otherwise says in one sentence what is wrong, naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from station.core.atomic import atomic_path
from station.core.errors import StationError

__all__ = ["load_versioned", "save_json", "save_versioned"]


def save_json(path: str | Path, data: dict[str, Any], *, indent: int | None = None) -> None:
    """Write ``data`` as JSON to ``path``, whole or not at all."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=indent))


def save_versioned(
    path: str | Path, format_name: str, version: int, fields: dict[str, Any], *, indent: int | None = None
) -> None:
    """Write ``{"format": format_name, "version": version, **fields}`` to ``path``."""
    save_json(path, {"format": format_name, "version": version, **fields}, indent=indent)


def load_versioned(
    path: str | Path, format_name: str, version: int, what: str, error: type[StationError] = StationError
) -> dict[str, Any]:
    """The object in ``path`` (``what`` names the kind of file in errors, raised as ``error``)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):  # nested past Python's stack
        raise error(f"{what} {path} is truncated or not valid JSON") from None
    if not isinstance(data, dict) or data.get("format") != format_name:
        raise error(f"{path} is not a station {what}")
    if data.get("version") != version:
        raise error(f"{path} has version {data.get('version')!r}; this station reads {version}")
    return data
