"""Method registries: each family of interchangeable algorithms as one table of records.

A :class:`Method` is one record: its short name, the function, where it comes from (a
paper, or what it approximates) and, where it has tunables, an options dataclass whose
field defaults are the method's defaults. A :class:`Registry` holds a family; the CLI's
``choices``, the settings' checks, the report's sweeps and the tests' parametrisations all
read its keys, so adding a method is one function and one record.

Calls go through :meth:`Registry.call`, which hands each method only the keyword arguments
its signature takes, as colour-science's ``filter_kwargs`` does: a sampler that keeps no
buffers is not given any. User options go through :meth:`Registry.options`, which builds the
chosen method's options from the keys that are its own and refuses a key that no method of
the family knows.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from station.core.errors import StationError

__all__ = ["BACKENDS", "Method", "Registry", "check_choice"]

F = TypeVar("F", bound=Callable[..., Any])

BACKENDS = ("opencl", "numpy")
"""Where a stage with a kernel runs: the OpenCL kernel, or its float64 numpy reference."""


def check_choice(what: str, value: str, choices: tuple[str, ...] | Mapping[str, object]) -> str:
    """``value`` when it is one of ``choices``, else the one-sentence error naming them."""
    if value not in choices:
        raise StationError(f"unknown {what} {value!r}; choose one of {', '.join(choices)}")
    return value


@dataclass(frozen=True)
class Method(Generic[F]):
    """One algorithm of a family: name, function, source, and its options (a dataclass) if any."""

    name: str
    function: F
    reference: str
    options: type | None = None

    def accepts(self, keyword: str) -> bool:
        """Whether the function takes ``keyword`` as a keyword argument."""
        return keyword in _keywords(self.function)


class Registry(Mapping[str, Method[F]]):
    """The methods of one family (``kind`` names it in errors), by name, in a fixed order."""

    def __init__(self, kind: str, *methods: Method[F]) -> None:
        self.kind = kind
        self._methods = {method.name: method for method in methods}

    def __getitem__(self, name: str) -> Method[F]:
        return self._methods[check_choice(self.kind, name, self._methods)]

    def __iter__(self) -> Iterator[str]:
        return iter(self._methods)

    def __len__(self) -> int:
        return len(self._methods)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._methods)

    def check(self, name: str) -> str:
        """``name`` when it is a method of this family, else the one-sentence error."""
        return check_choice(self.kind, name, self._methods)

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call method ``name`` with ``args`` and those of ``kwargs`` its signature takes: callers
        hand over what any method of the family might use."""
        method = self[name]
        return method.function(*args, **{key: value for key, value in kwargs.items() if method.accepts(key)})

    def options(self, name: str, given: Mapping[str, object]) -> Any:
        """Method ``name``'s options from ``given``: its own keys (defaults for the rest);
        keys that another method of the family takes are left out."""
        method = self[name]
        fields = {m.name: _fields(m.options) for m in self._methods.values()}
        for key in given:
            if not any(key in names for names in fields.values()):
                known = sorted({f for names in fields.values() for f in names}) or ["none"]
                raise StationError(f"no {self.kind} takes the option {key!r}; they take {', '.join(known)}")
        if method.options is None:
            return None
        return method.options(**{key: value for key, value in given.items() if key in fields[name]})


@functools.cache
def _keywords(function: Callable[..., Any]) -> frozenset[str]:
    """The names a function takes as keyword arguments (signatures are slow to inspect per call)."""
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return frozenset(name for name, p in inspect.signature(function).parameters.items() if p.kind in kinds)


def _fields(options: type | None) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(options)) if options is not None else ()
