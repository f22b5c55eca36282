"""URIs of sources (``scheme://target?key=value&…``) and walls (``scheme:target?…``), parsed into
typed keyword arguments.

The keys a source or a wall accepts are the keyword-only parameters of its constructor,
typed by their annotations, so its documentation and its URI never disagree.
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Callable, Collection
from dataclasses import dataclass
from urllib.parse import parse_qsl, urlsplit

from station.core.errors import StationError

__all__ = ["Uri", "keyword_arguments", "parse_uri", "parse_wall_uri"]

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


@dataclass(frozen=True)
class Uri:
    """A parsed URI; ``target`` is the host and path joined (a name, a folder or an address);
    ``label`` names it in errors."""

    text: str
    scheme: str
    target: str
    params: dict[str, str]
    label: str


def parse_uri(text: str) -> Uri:
    """Split a source URI, or say in one sentence why it is not one."""
    if "://" not in text:
        raise StationError(f"source {text!r} is not a URI like fake://mirrorball or replay://DIR")
    parts = urlsplit(text)
    target = parts.netloc + parts.path
    params = _params(f"source {text!r}", parts.query)
    return Uri(
        text=text, scheme=parts.scheme, target=target, params=params, label=f"{parts.scheme}://{target}"
    )


def parse_wall_uri(text: str, schemes: Collection[str]) -> Uri:
    """Split a wall URI such as ``files:out/frames?exr=0`` or ``http://127.0.0.1:8080``, whose
    scheme must be one of ``schemes``."""
    scheme, sep, rest = text.partition(":")
    if not sep or scheme not in schemes:
        known = ", ".join(f"{name}:" for name in schemes)
        raise StationError(f"wall {text!r} is not one of {known}")
    target, _, query = rest.partition("?")
    params = _params(f"wall {text!r}", query)
    return Uri(
        text=text, scheme=scheme, target=target.removeprefix("//"), params=params, label=f"the {scheme}: wall"
    )


def _params(what: str, query: str) -> dict[str, str]:
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError as exc:
        raise StationError(f"{what} has a malformed query {query!r}") from exc
    params: dict[str, str] = {}
    for key, value in pairs:
        if key in params:
            raise StationError(f"{what} gives {key!r} twice")
        params[key] = value
    return params


def keyword_arguments(
    uri: Uri, factory: Callable, *, hidden: tuple[str, ...] = (), also: tuple[str, ...] = ()
) -> dict:
    """Convert ``uri.params`` to the types of ``factory``'s keyword-only parameters; ``also`` names
    the options the URI takes elsewhere (taken out of ``uri`` by the caller), for the error."""
    hints = typing.get_type_hints(factory.__init__ if inspect.isclass(factory) else factory)
    accepted = {
        name: hints.get(name, str)
        for name, p in inspect.signature(factory).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in hidden
    }
    out = {}
    for key, raw in uri.params.items():
        if key not in accepted:
            known = ", ".join(sorted({*accepted, *also})) or "none"
            raise StationError(f"{uri.label} has no option {key!r}; it takes {known}")
        out[key] = _convert(uri, key, raw, accepted[key])
    return out


def _convert(uri: Uri, key: str, raw: str, kind: object) -> object:
    options = [a for a in typing.get_args(kind) if a is not type(None)] or [kind]
    target = options[0]
    where = f"{uri.label}: {key}={raw!r}"
    if typing.get_origin(target) is tuple:  # numbers separated by commas, as in offset_px=12,-3
        kinds = typing.get_args(target)
        parts = raw.split(",")
        if len(parts) != len(kinds):
            raise StationError(f"{where} is not {len(kinds)} numbers separated by commas")
        return tuple(
            _convert(uri, key, part, part_kind) for part, part_kind in zip(parts, kinds, strict=True)
        )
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
            raise StationError(
                f"{where} is not {'a whole number' if target is int else 'a number'}"
            ) from None
        if target is float and value != value:
            raise StationError(f"{where} is not a number")
        return value
    return raw
