"""What every command's parser shares: one-sentence usage errors, and the argument types the
commands have in common (exposure lists, lens and circle numbers, pixel regions)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import NoReturn

from station.core.errors import StationError
from station.core.frames import parse_seconds
from station.core.lens_file import read_lens_file
from station.core.registry import Registry

__all__ = ["LENS_HELP", "Parser", "add_method", "exposures", "grey_patch", "lens", "numbers"]


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake as one sentence and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise StationError(f"{message} (see {self.prog} --help)")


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
