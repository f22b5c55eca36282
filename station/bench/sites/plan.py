"""How long and how often each part of ``station bench sites`` runs (:class:`Plan`, full or
``--quick``), and the fixed settings every part shares: the fixture both sites replay, the
lighting interval, how long a process may take to start."""

from __future__ import annotations

from dataclasses import dataclass

from station.core.checkout import DEMO_FIXTURE

__all__ = ["BRACKETS", "LIGHTING_INTERVAL_S", "MB", "MODULE", "START_TIMEOUT_S", "URI", "Plan"]

URI = f"replay://{DEMO_FIXTURE}?loop=1"
LIGHTING_INTERVAL_S = 0.3
"""Site A's shortest time between brackets here: each takes ~40 ms of capture and ~40 ms of
lighting, so a new lighting leaves every ~0.4 s."""
START_TIMEOUT_S = 60.0
"""How long a process may take to start (imports, the pipeline, the OpenCL builds)."""
BRACKETS = 4
"""Brackets the Site A core of part 3 cycles through."""
MB = 1e6
MODULE = "station.bench.sites"
"""The benchmark's package, as its child processes run it (``python -m``, its ``__main__``)."""


@dataclass(frozen=True)
class Plan:
    """How long and how often each part runs."""

    repeats: int
    seconds: float
    """Each Site B run of parts 1 and 4, past its start-up."""
    messages: int
    """Part 5: lightings passed one at a time per transport."""
    updates: int
    """Part 3: full Site A updates timed (and as many publishes of a ready lighting, twice)."""
    fanout: tuple[int, ...]
    fanout_seconds: float
    fanout_hz: float
    down_s: float
    """Part 7: how long Site A stays killed."""
    stall_s: float
    heartbeat_s: float
    heartbeat_timeout_s: float
    """Part 7's stall: short heartbeats, so the stall shows within the stall."""

    @classmethod
    def full(cls, repeats: int | None, seconds: float | None) -> Plan:
        return cls(repeats or 3, seconds or 10.0, 500, 30, (1, 4, 16), 10.0, 5.0, 3.0, 5.0, 0.5, 2.0)

    @classmethod
    def quick(cls, repeats: int | None, seconds: float | None) -> Plan:
        return cls(repeats or 1, seconds or 4.0, 100, 8, (1, 4), 3.0, 5.0, 1.0, 2.5, 0.25, 1.0)
