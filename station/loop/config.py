"""Options from a TOML file (``--config``), checked against the settings before anything runs.

Each ``[section]`` is one field of :class:`~station.loop.settings.Settings` and each key one
field of that section's dataclass, typed by its annotation, so the file's schema is the
settings' own and cannot drift from it. Every key is optional; command-line options
override the file. :func:`describe` lists the sections and keys with their defaults, and
:func:`example` writes a whole commented file (``station config --defaults``), each key's comment
the first sentence of its field's docstring, so the example cannot drift from the settings either.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import json
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from station.core.errors import StationError
from station.loop.settings import Settings

__all__ = ["EXAMPLE", "describe", "example", "load_config", "settings_from"]

EXAMPLE = Path(__file__).with_name("station.example.toml")
"""The shipped example config: every key at its default, as :func:`example` writes it."""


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


def example(settings: Settings | None = None) -> str:
    """A commented TOML file holding every section and key of ``settings`` (every default when
    None), each key under a one-line comment; a key whose value is unset is written commented out."""
    settings = settings or Settings()
    lines = [
        "# station.toml for `station run --config`: every section and key, one comment each.",
        "# Printed by `station config`; a key a file leaves out keeps its default",
        "# (`station config --defaults`), so keep only the keys you change.",
    ]
    for section, kind in _hints(Settings).items():
        values, notes = getattr(settings, section), _field_notes(kind)
        about = _first_sentence(inspect.getdoc(kind) or "", kind)
        lines += ["", f"[{section}]  # {about[:1].upper()}{about[1:]}"]
        for key, annotation in _hints(kind).items():
            lines.append(f"# {notes.get(key) or _type_name(annotation) + '.'}")
            value = getattr(values, key)
            if value is None:
                lines.append(f"# {key} = …  (unset; {_type_name(annotation)})")
            else:
                lines.append(f"{key} = {_toml(value)}")
    return "\n".join(lines) + "\n"


def _field_notes(kind: type) -> dict[str, str]:
    """Field name → the first sentence of its attribute docstring (the string after the field)."""
    body = ast.parse(inspect.getsource(kind)).body[0]
    assert isinstance(body, ast.ClassDef)
    notes = {}
    for field, after in zip(body.body, body.body[1:], strict=False):
        if (
            isinstance(field, ast.AnnAssign)
            and isinstance(field.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            notes[field.target.id] = _first_sentence(after.value.value, kind)
    return notes


ROLE = re.compile(r":\w+:`~?([\w.]+)`")
"""A Sphinx cross-reference, ``:data:`~station.lighting.sampling.SAMPLERS```."""
LONG = 110
"""A comment longer than this is cut at its first colon or semicolon (what follows is the evidence)."""


def _first_sentence(text: str, kind: type) -> str:
    """``text``'s first sentence on one line (cut at its first colon or semicolon when long), its references
    to a family of choices written as the choices (``"a" | "b"``), others by their last name."""
    text = ROLE.sub(lambda match: _choices(match.group(1), kind), " ".join(text.split()))
    text = re.sub(r"^``\[\w+\]``: ", "", text).replace("``", "")
    end = re.search(r"\.(\s+[A-Z]|$)", text)
    sentence = text if end is None else text[: end.start() + 1]
    if len(sentence) > LONG:
        sentence = sentence[: _first_clause_end(sentence)]
    return sentence if sentence.endswith(".") else sentence + "."


def _first_clause_end(text: str) -> int:
    """Where ``text``'s first colon or semicolon outside parentheses is, else its length."""
    depth = 0
    for i, char in enumerate(text):
        depth += {"(": 1, ")": -1}.get(char, 0)
        if depth == 0 and text[i : i + 2] in (": ", "; "):
            return i
    return len(text)


def _choices(name: str, kind: type) -> str:
    """The names of the registry or tuple of choices called ``name`` (dotted, or in ``kind``'s
    module), or just its last name where it is neither."""
    module_name, _, attribute = name.rpartition(".")
    try:
        found = getattr(importlib.import_module(module_name or kind.__module__), attribute)
    except (ImportError, AttributeError):
        return attribute
    names = getattr(found, "names", found)
    if isinstance(names, tuple) and all(isinstance(n, str) for n in names):
        return " | ".join(f'"{n}"' for n in names)
    return attribute


def _type_name(annotation: Any) -> str:
    """What a value of ``annotation`` is, in words: ``a string``, ``a list of numbers``."""
    options = [a for a in typing.get_args(annotation) if a is not type(None)]
    if isinstance(annotation, types.UnionType) and len(options) == 1:
        annotation = options[0]
    if typing.get_origin(annotation) is tuple:
        return f"a list of {_type_name(typing.get_args(annotation)[0])[2:]}s"
    names = {str: "a string", int: "an integer", float: "a number", bool: "true or false"}
    return names.get(annotation, str(annotation))


def _toml(value: Any) -> str:
    """``value`` (a string, number, bool or tuple of them) as a TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    return repr(value)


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
