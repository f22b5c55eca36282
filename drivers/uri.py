"""Source URIs: ``scheme://target?key=value&…``, parsed into typed keyword arguments.

The keys a source accepts are the keyword parameters of its constructor, typed by
their annotations, so a driver's documentation and its URI never disagree.
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Callable
from dataclasses import dataclass
from urllib.parse import parse_qsl, urlsplit

from station.core.errors import StationError

__all__ = ["SourceUri", "keyword_arguments", "parse_uri"]

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


@dataclass(frozen=True)
class SourceUri:
    """A parsed source URI; ``target`` is the host and path joined (a name or a folder)."""

    text: str
    scheme: str
    target: str
    params: dict[str, str]


def parse_uri(text: str) -> SourceUri:
    """Split a URI, or say in one sentence why it is not one."""
    if "://" not in text:
        raise StationError(f"source {text!r} is not a URI like fake://mirrorball or replay://DIR")
    parts = urlsplit(text)
    try:
        pairs = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
    except ValueError as exc:
        raise StationError(f"source {text!r} has a malformed query {parts.query!r}") from exc
    params: dict[str, str] = {}
    for key, value in pairs:
        if key in params:
            raise StationError(f"source {text!r} gives {key!r} twice")
        params[key] = value
    return SourceUri(text=text, scheme=parts.scheme, target=parts.netloc + parts.path, params=params)


def keyword_arguments(uri: SourceUri, factory: Callable, *, hidden: tuple[str, ...] = ()) -> dict:
    """Convert ``uri.params`` to the types of ``factory``'s keyword-only parameters."""
    hints = typing.get_type_hints(factory.__init__ if inspect.isclass(factory) else factory)
    accepted = {
        name: hints.get(name, str)
        for name, p in inspect.signature(factory).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in hidden
    }
    out = {}
    for key, raw in uri.params.items():
        if key not in accepted:
            known = ", ".join(sorted(accepted)) or "none"
            raise StationError(f"{uri.scheme}://{uri.target} has no parameter {key!r}; it takes {known}")
        out[key] = _convert(uri, key, raw, accepted[key])
    return out


def _convert(uri: SourceUri, key: str, raw: str, kind: object) -> object:
    options = [a for a in typing.get_args(kind) if a is not type(None)] or [kind]
    target = options[0]
    where = f"{uri.scheme}://{uri.target}: {key}={raw!r}"
    if target is bool:
        if raw.lower() in _TRUE:
            return True
        if raw.lower() in _FALSE:
            return False
        raise StationError(f"{where} is not a yes/no value (use 1 or 0)")
    if target in (int, float):
        try:
            value = target(raw)
        except ValueError:
            raise StationError(f"{where} is not {'an integer' if target is int else 'a number'}") from None
        if target is float and value != value:
            raise StationError(f"{where} is not a number")
        return value
    return raw
