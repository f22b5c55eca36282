"""The small helpers the parts share: a telemetry file's records, this process's CPU seconds,
the material Site A tells its Site Bs, a median that passes over missing figures, and the note
printed under a table."""

from __future__ import annotations

import contextlib
import json
import resource
import statistics
import textwrap
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from station.loop.settings import Settings

__all__ = ["cpu_s", "material", "median", "note", "read_telemetry"]


def read_telemetry(path: Path) -> list[dict[str, Any]]:
    """The records of a Site B's ``--telemetry`` file so far (a line half written is passed over)."""
    records = []
    if path.is_file():
        for line in path.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                records.append(json.loads(line))
    return records


def cpu_s() -> float:
    """This process's CPU seconds so far, every thread (the ZeroMQ I/O threads too)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def material(settings: Settings) -> dict[str, Any]:
    """What ``station publish`` tells its Site Bs it culled and prefiltered for."""
    return {
        **asdict(settings.material),
        "diffuse": settings.relight.diffuse,
        "specular": settings.relight.specular,
    }


def median(values: Sequence[float | None]) -> float:
    """The median of the figures given (None: missing), NaN when there are none."""
    numbers = [v for v in values if v is not None]
    return statistics.median(numbers) if numbers else float("nan")


def note(text: str) -> None:
    """``text`` under a table, wrapped at 110 and indented two spaces."""
    print(textwrap.fill(text, 110, initial_indent="  ", subsequent_indent="  "), flush=True)
