"""The live loop's once-a-second record: JSON lines to ``--telemetry FILE``, each wall's
:meth:`~station.walls.Wall.stats` and the status line.

Each record carries ``format`` and ``version`` and holds ``fps`` over the last second (from the
end of start-up, :meth:`Telemetry.restart`), p50 and p99 end-to-end latency (subject frame in
to wall done) over the last second, milliseconds per stage (warm medians over the stage
window), the lights kept, the exposures of the latest good bracket, dropped frames and the
warnings raised since the last record, with what the loop adds (:meth:`LiveLoop._snapshot
<station.loop.live.LiveLoop>`): the camera's state, the lighting's time, age and staleness,
``warm`` and ``startup_s``. Warnings also go to the log at once (``logging``), each distinct
message once per incident (:meth:`Telemetry.warn` with a key opens an incident and
:meth:`Telemetry.resolve` ends it, logging how it ended).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np

from station.core.atomic import WriteError

__all__ = ["FORMAT", "VERSION", "Telemetry", "percentiles_ms", "status_line"]

FORMAT = "station-telemetry"
VERSION = 1

logger = logging.getLogger(__name__)


def percentiles_ms(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None}
    p50, p99 = np.percentile(values, [50, 99])
    return {"p50": round(float(p50), 2), "p99": round(float(p99), 2)}


class Telemetry:
    def __init__(
        self,
        path: str | Path | None = None,
        *,
        on_status: Callable[[str], None] | None = None,
        period_s: float = 1.0,
    ) -> None:
        self.period_s = period_s
        self.on_status = on_status
        self._path = path
        self._file: IO[str] | None = open(path, "w", encoding="utf-8") if path else None  # noqa: SIM115
        self._lock = threading.Lock()
        self._latest_ms: deque[float] = deque(maxlen=100_000)
        self._all_ms: deque[float] = deque(maxlen=20_000)
        self._warnings: list[str] = []
        self._open_incidents: set[str] = set()
        self.warning_count = 0
        self._last_tick = time.perf_counter()
        self._frames_at_last_tick = 0
        self.records = 0

    def frame_shown(self, latency_ms: float) -> None:
        with self._lock:
            self._latest_ms.append(latency_ms)
            self._all_ms.append(latency_ms)

    def warn(self, message: str, key: str | None = None) -> None:
        """Record and log a warning; with ``key``, only the first of an incident is logged."""
        with self._lock:
            if key is not None:
                if key in self._open_incidents:
                    return
                self._open_incidents.add(key)
            self._warnings.append(message)
            self.warning_count += 1
        logger.warning(message)

    def resolve(self, key: str, message: str | None = None) -> None:
        """End an incident (the next warning with ``key`` is logged again)."""
        with self._lock:
            was_open = key in self._open_incidents
            self._open_incidents.discard(key)
        if was_open and message:
            logger.info(message)

    def latency_ms(self) -> dict[str, float | None]:
        """p50 and p99 over the whole run (its last 20,000 frames)."""
        with self._lock:
            return percentiles_ms(list(self._all_ms))

    def restart(self, now: float, frames: int) -> None:
        """Start the next record's period at ``now`` with ``frames`` counted (the end of
        start-up), so the first warm record's fps holds no start-up."""
        self._last_tick, self._frames_at_last_tick = now, frames

    def due(self, now: float) -> bool:
        return now - self._last_tick >= self.period_s

    def tick(self, now: float, frames: int, snapshot: dict) -> dict:
        """Close one period: the record of it, written and shown."""
        with self._lock:
            latencies, self._latest_ms = list(self._latest_ms), deque(maxlen=100_000)
            warnings, self._warnings = self._warnings, []
        elapsed = now - self._last_tick
        fps = (frames - self._frames_at_last_tick) / elapsed if elapsed > 0 else 0.0
        self._last_tick, self._frames_at_last_tick = now, frames
        record = {
            "format": FORMAT,
            "version": VERSION,
            "time": round(time.time(), 3),
            "frames": frames,
            "fps": round(fps, 2),
            "latency_ms": percentiles_ms(latencies),
            **snapshot,
            "warnings": warnings,
        }
        if self._file is not None:
            try:
                self._file.write(json.dumps(record) + "\n")
                self._file.flush()
            except OSError as error:  # a full disk: stop the run with a sentence naming the file
                raise WriteError(f"cannot write telemetry {self._path}: {error.strerror or error}") from None
        self.records += 1
        if self.on_status is not None:
            self.on_status(status_line(record))
        return record

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def status_line(record: dict) -> str:
    """One record as the live status line: frames, fps, latency, lights, the lighting's age
    (stale or a camera away said in words), drops, then the stage medians."""
    latency = record["latency_ms"]
    stages = " ".join(f"{name} {ms:.1f}" for name, ms in record.get("stage_ms", {}).items())
    p50 = "–" if latency["p50"] is None else f"{latency['p50']:.0f}"
    p99 = "–" if latency["p99"] is None else f"{latency['p99']:.0f}"
    dropped = record.get("dropped", {})
    age = record.get("lighting_age_s")
    lighting = (
        ""
        if age is None
        else f", lighting {age:.1f} s old" + (" (STALE)" * record.get("lighting_stale", False))
    )
    camera = record.get("camera", "ok")
    state = "" if camera == "ok" else f", camera {camera}"
    site_a = record.get("site_a")
    if site_a is not None and not site_a.get("connected", True):
        state += ", Site A not reachable"
    warming = "" if record.get("warm", True) else " (starting)"
    return (
        f"{record['frames']} frames{warming}, {record['fps']:.1f} fps, latency p50 {p50} p99 {p99} ms, "
        f"{record.get('lights', 0)} lights{lighting}{state}, "
        f"dropped {sum(dropped.values()) if dropped else 0} | ms: {stages}"
    )
