"""What every command's parser shares: one-sentence usage errors, help that shows every default,
the inputs and outputs as named options (their old positional spellings kept, with a warning,
for one release), and the argument types the commands have in common (exposure lists, lens and
circle numbers, pixel regions)."""

from __future__ import annotations

import argparse
import copy
import logging
import math
import weakref
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import NoReturn

from station.core.errors import StationError
from station.core.frames import parse_seconds
from station.core.lens_file import read_lens_file
from station.core.registry import Registry

__all__ = [
    "CONFIG_HELP",
    "LENS_HELP",
    "HelpFormatter",
    "Parser",
    "RawHelpFormatter",
    "add_input",
    "add_method",
    "exposures",
    "grey_patch",
    "lens",
    "numbers",
    "resolve_inputs",
]

logger = logging.getLogger(__name__)

CONFIG_HELP = (
    "TOML file with options, one [section] per stage; `station config --defaults` prints every "
    "section and key with its default"
)
"""The help of every ``--config`` option."""


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake as one sentence and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise StationError(f"{message} (see {self.prog} --help)")


class HelpFormatter(argparse.HelpFormatter):
    """Help that shows the default of each option that takes a value and has one
    (``(default: 128)``), and marks a needed input as needed in the usage line, though argparse
    itself does not require it. A default of None shows nothing: such an option's help says
    what leaving it out means."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if "(default" in text or action.nargs == 0 or default in (None, argparse.SUPPRESS):
            return text  # a flag (no value) has no default worth saying
        if isinstance(default, tuple | list):
            default = ",".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in default)
        return f"{text} (default: {str(default).replace('%', '%%')})"

    def add_usage(
        self,
        usage: str | None,
        actions: Iterable[argparse.Action],
        groups: Iterable[argparse._MutuallyExclusiveGroup],
        prefix: str | None = None,
    ) -> None:
        shown = []
        for action in actions:
            if action in _NEEDED:
                action = copy.copy(action)
                action.required = True
            shown.append(action)
        super().add_usage(usage, shown, groups, prefix)


class RawHelpFormatter(argparse.RawDescriptionHelpFormatter, HelpFormatter):
    """:class:`HelpFormatter` that keeps the description's and epilog's own line breaks."""


@dataclass(frozen=True)
class Input:
    """A file or URI a command reads or writes, given as ``flag``. ``old`` names the hidden
    positional that spelled it before this grammar; the last of its words goes to the ``last``
    option where one is named (``record SOURCE… DIR``)."""

    dest: str
    flag: str
    metavar: str
    needed: bool
    old: str | None
    repeated: bool
    last: str | None


_NEEDED: weakref.WeakSet[argparse.Action] = weakref.WeakSet()
"""The options of needed inputs, which :meth:`HelpFormatter.add_usage` shows as required."""


def add_input(
    parser: argparse.ArgumentParser,
    flag: str,
    metavar: str,
    help: str,
    *,
    needed: bool = True,
    old: bool = False,
    repeated: bool = False,
    last: str | None = None,
) -> None:
    """A file or URI option (``--image IMAGE``, repeatable with ``repeated``). With ``old``, the
    positional spelling of before is kept, hidden, and :func:`resolve_inputs` moves it here with
    a warning; a needed input is checked there too, as an old spelling may give it."""
    dest = flag.lstrip("-").replace("-", "_")
    action = parser.add_argument(
        flag, metavar=metavar, help=help, action="append" if repeated else "store", dest=dest
    )
    if needed:
        _NEEDED.add(action)
    spec = Input(dest, flag, metavar, needed, f"old_{dest}" if old else None, repeated, last)
    if spec.old:
        parser.add_argument(spec.old, nargs="*" if repeated else "?", help=argparse.SUPPRESS)
    parser.set_defaults(inputs=(*(parser.get_default("inputs") or ()), spec))


def resolve_inputs(args: argparse.Namespace, extra: Sequence[str]) -> None:
    """Move each old positional spelling in ``args`` to its option, warning once per spelling,
    then refuse a needed input that neither gives. ``extra``, the words argparse left over,
    belong to a repeated old spelling (``record A B --frames 2 DIR``); anything else left over,
    or an input given both ways, is a usage error."""
    inputs: tuple[Input, ...] = getattr(args, "inputs", ())
    repeated = next((spec for spec in inputs if spec.old and spec.repeated), None)
    if extra and (repeated is None or any(word.startswith("-") for word in extra)):
        raise StationError(f"unrecognized arguments: {' '.join(extra)} (see station {args.command} --help)")
    for spec in inputs:
        if spec.old:
            _move_old(args, spec, list(extra) if spec is repeated else [])
    for spec in inputs:
        if spec.needed and not getattr(args, spec.dest):
            raise StationError(f"station {args.command} needs {spec.flag} {spec.metavar}")


def _move_old(args: argparse.Namespace, spec: Input, extra: list[str]) -> None:
    """``spec``'s old positional words (and ``extra``) into its option, with the warning. The
    last word goes to the ``last`` option unless that option was given itself; an input given
    both as its option and as old words is refused."""
    inputs: tuple[Input, ...] = args.inputs
    assert spec.old is not None
    given = getattr(args, spec.old)
    old = [*given, *extra] if spec.repeated else ([] if given is None else [given])
    if not old:
        return
    if getattr(args, spec.dest):
        raise StationError(f"give station {args.command} {spec.flag} once, not also as a positional")
    new = f"{spec.flag} {spec.metavar}"
    if spec.last and not getattr(args, spec.last):  # the last word is the ``last`` option's
        last = next(i for i in inputs if i.dest == spec.last)
        if len(old) == 1:
            raise StationError(f"station {args.command} needs {last.flag} {last.metavar}")
        *old, final = old
        setattr(args, spec.last, final)
        new = f"{new} … {last.flag} {last.metavar}"
    setattr(args, spec.dest, old if spec.repeated else old[0])
    logger.warning("station %s with a positional %s is deprecated; write %s", args.command, spec.metavar, new)


def exposures(text: str) -> list[float]:
    """``1/1000,1/250,1/60`` → seconds."""
    return [parse_seconds(part) for part in text.split(",") if part.strip()]


LENS = "fx,fy,cx,cy"
"""How a lens is written on the command line: pinhole focal lengths and principal point, in pixels."""
LENS_HELP = (
    "fx,fy,cx,cy in pixels, or an OpenCV FileStorage file (camera.xml) holding the camera matrix; "
    "OpenCV's pixel convention: the principal point in pixels, the centre of pixel (i, j) at (i, j)"
)
"""The help of every ``--intrinsics`` option."""


def grey_patch(text: str) -> tuple[int, int, int, int]:
    """``x,y,w,h`` in whole pixels."""
    try:
        x, y, w, h = (int(p) for p in text.split(","))
    except ValueError:
        raise StationError(f"--grey {text!r} is not x,y,w,h in whole pixels") from None
    return x, y, w, h


def lens(text: str) -> tuple[float, float, float, float]:
    """``--intrinsics``: ``fx,fy,cx,cy``, or the path of an OpenCV FileStorage file with the camera matrix."""
    if "," not in text:
        return read_lens_file(text)
    fx, fy, cx, cy = numbers(4, LENS)(text)
    return fx, fy, cx, cy


def numbers(count: int, form: str) -> Callable[[str], tuple[float, ...]]:
    """A parser of ``count`` comma-separated finite numbers, named ``form`` in its error."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(part) for part in text.split(","))
        except ValueError:
            values = ()
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise StationError(f"{text!r} is not {form}")
        return values

    return parse


def add_method(
    parser: argparse.ArgumentParser, flag: str, what: str, registry: Registry, default: str
) -> None:
    """An option choosing one of a family's methods: the registry's names, each with where it
    comes from in the help, and the settings' default."""
    described = "; ".join(f"{name} ({registry[name].reference})" for name in registry)
    parser.add_argument(flag, choices=registry.names, default=default, help=f"{what}: {described}")
