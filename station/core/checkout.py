"""Where a source checkout keeps what the wheel does not install: the bundled fixture, the
benchmarks, the tests, and the shared real data beside the checkout (``../shared/data``).

Every module that needs one of these paths takes it from here, so they are worked out once.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["BENCH", "CHECKOUT", "DEMO_FIXTURE", "SHARED_DATA", "TESTS"]

CHECKOUT = Path(__file__).resolve().parents[2]
"""The repository root when the station runs from a source checkout."""
DEMO_FIXTURE = CHECKOUT / "fixtures" / "demo"
BENCH = CHECKOUT / "bench"
TESTS = CHECKOUT / "tests"
SHARED_DATA = CHECKOUT.parent / "shared" / "data"
"""Real reference data (Memorial, probes, Kinect frames, ball photos); absent on a fresh machine."""
