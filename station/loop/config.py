"""Options from a TOML file (``--config``), checked against the settings before anything runs.

Each ``[section]`` is one field of :class:`~station.loop.settings.Settings` and each key one
field of that section's dataclass, typed by its annotation, so the file's schema is the
settings' own and cannot drift from it. Every key is optional; command-line options
override the file. :func:`describe` lists the sections and keys with their defaults.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from station.core.errors import StationError
from station.loop.settings import Settings

__all__ = ["describe", "load_config", "settings_from"]


def load_config(path: str | Path | None) -> Settings:
    """The settings of a config file; every default when ``path`` is None."""
    if path is None:
        return Settings()
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StationError(f"config file {path} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StationError(f"config file {path} is not valid TOML ({exc})") from None
    try:
        return settings_from(data)
    except StationError as error:
        raise StationError(f"config file {path}: {error}") from None


def settings_from(data: dict[str, Any]) -> Settings:
    """Settings from ``{section: {key: value}}``, each value checked against its field's type."""
    sections = _hints(Settings)
    values = {}
    for section, table in data.items():
        if section not in sections:
            raise StationError(f"unknown section [{section}]; known: {', '.join(sections)}")
        if not isinstance(table, dict):
            raise StationError(f"{section} must be a [section] table")
        values[section] = _bind(section, sections[section], table)
    return Settings(**values)


def describe() -> str:
    """Every section and key with its default, for ``--help``."""
    lines = []
    for section, kind in _hints(Settings).items():
        defaults = kind()
        keys = ", ".join(f"{f.name} = {getattr(defaults, f.name)!r}" for f in dataclasses.fields(kind))
        lines.append(f"[{section}] {keys}")
    return "\n".join(lines)


def _bind(section: str, kind: type, table: dict[str, Any]) -> Any:
    fields = _hints(kind)
    values = {}
    for key, value in table.items():
        if key not in fields:
            raise StationError(f"[{section}] has no key {key!r}; known: {', '.join(fields)}")
        values[key] = _convert(f"[{section}] {key} = {value!r}", value, fields[key])
    return kind(**values)


def _convert(where: str, value: Any, annotation: Any) -> Any:
    """``value`` as the annotated type (int is taken for float, a list for a tuple), or an error."""
    options = [a for a in typing.get_args(annotation) if a is not type(None)]
    if isinstance(annotation, types.UnionType) and len(options) == 1:
        annotation = options[0]
    origin = typing.get_origin(annotation)
    if origin is tuple:
        item = typing.get_args(annotation)[0]
        if not isinstance(value, list):
            raise StationError(f"{where} should be a list")
        return tuple(_convert(where, v, item) for v in value)
    wanted = (int, float) if annotation is float else (annotation,)
    if isinstance(value, bool) != (annotation is bool) or not isinstance(value, wanted):
        raise StationError(f"{where} should be {' or '.join(k.__name__ for k in wanted)}")
    return float(value) if annotation is float else value


def _hints(kind: type) -> dict[str, Any]:
    """Field name → resolved type annotation of a settings dataclass."""
    hints = typing.get_type_hints(kind)
    return {f.name: hints[f.name] for f in dataclasses.fields(kind)}
