"""What every command's parser shares: one-sentence usage errors, and the argument types the
commands have in common (exposure lists, lens and circle numbers, pixel regions)."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from station.core.errors import StationError
from station.core.frames import parse_seconds
from station.core.imageio import atomic_path

__all__ = ["Parser", "exposures", "numbers", "region", "write_json"]


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake as one sentence and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise StationError(f"{message} (see {self.prog} --help)")


def exposures(text: str) -> list[float]:
    """``1/1000,1/250,1/60`` → seconds."""
    return [parse_seconds(part) for part in text.split(",") if part.strip()]


def region(text: str) -> tuple[int, int, int, int]:
    """``x,y,w,h`` in whole pixels."""
    try:
        x, y, w, h = (int(p) for p in text.split(","))
    except ValueError:
        raise StationError(f"--grey {text!r} is not x,y,w,h in whole pixels") from None
    return x, y, w, h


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


def write_json(path: str | Path, data: dict[str, Any]) -> None:
    """``data`` as indented JSON at ``path``, whole or not at all."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))
