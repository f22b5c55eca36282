"""How the station times its work: milliseconds per stage in the loop (:class:`StageTimes`), the
one rule the benchmarks share, the median of repeated wall-clock runs after a warm-up, and a
one-shot command's compute apart from its start-up (:func:`time_stage`)."""

from __future__ import annotations

import statistics
import threading
import time
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

__all__ = ["StageTimes", "StageTiming", "duration", "median_ms", "time_stage"]

T = TypeVar("T")
S = TypeVar("S")


def median_ms(work: Callable[[], object], repeats: int) -> float:
    """Median milliseconds of ``repeats`` calls of ``work``, after one untimed call (caches,
    program builds, first-touch page faults)."""
    work()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


@dataclass(frozen=True)
class StageTiming:
    """One stage of a single command: ``first_ms`` for making it and its first call (start-up and
    compute), ``compute_ms`` for a second call on the same input (compute alone, as a warm loop
    sees it)."""

    name: str
    first_ms: float
    compute_ms: float

    @property
    def startup_ms(self) -> float:
        """What the first call cost beyond the compute: builds, tables, first-touch page faults."""
        return max(self.first_ms - self.compute_ms, 0.0)

    def describe(self, startup: str) -> str:
        """``normals: 4.1 ms compute (start-up 1.9 s: OpenCL build)``; ``startup`` says what it was."""
        start = f"start-up {duration(self.startup_ms)}: {startup}"
        return f"{self.name}: {duration(self.compute_ms)} compute ({start})"


def time_stage(name: str, make: Callable[[], S], call: Callable[[S], T]) -> tuple[T, StageTiming]:
    """Make a stage and call it twice on the same input: the second call's result, and its time
    apart from the first's (making it, program builds, tables), so that a single command reports
    what a frame costs once it runs and, apart, what its start costs."""
    start = time.perf_counter()
    stage = make()
    call(stage)
    first = time.perf_counter()
    result = call(stage)
    end = time.perf_counter()
    return result, StageTiming(name, (first - start) * 1e3, (end - first) * 1e3)


def duration(ms: float) -> str:
    """Milliseconds as a person reads them: ``4.1 ms``, ``950 ms``, ``1.9 s``."""
    if ms >= 1e3:
        return f"{ms / 1e3:.1f} s"
    return f"{ms:.1f} ms" if ms < 100 else f"{ms:.0f} ms"


class StageTimes:
    """Wall-clock milliseconds per stage over the last ``window`` calls, for the status line and summary.

    The window keeps a long-running loop's memory flat.
    """

    def __init__(self, window: int = 600) -> None:
        self.ms: dict[str, deque[float]] = defaultdict(lambda: deque(maxlen=window))
        self._lock = threading.Lock()  # the live loop's threads time their stages here at once

    def run(self, name: str, work: Callable[[], T]) -> T:
        start = time.perf_counter()
        result = work()
        self.add(name, (time.perf_counter() - start) * 1e3)
        return result

    def add(self, name: str, ms: float) -> None:
        with self._lock:
            self.ms[name].append(ms)

    def medians(self) -> dict[str, float]:
        with self._lock:
            return {name: float(np.median(values)) for name, values in self.ms.items()}
