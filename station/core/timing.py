"""How the station times its work: milliseconds per stage in the loop (:class:`StageTimes`), and
the one rule the benchmarks share, the median of repeated wall-clock runs after a warm-up."""

from __future__ import annotations

import statistics
import threading
import time
from collections import defaultdict, deque
from collections.abc import Callable
from typing import TypeVar

import numpy as np

__all__ = ["StageTimes", "median_ms"]

T = TypeVar("T")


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
