"""Where the station finds what it ships and what only a source checkout has: the bundled demo
fixture (package data, in the wheel too), the tests, and the shared real data beside the
checkout (``../shared/data``).

Every module that needs one of these paths takes it from here, so they are worked out once.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CHECKOUT", "DEMO_FIXTURE", "SHARED_DATA", "TESTS"]

PACKAGE = Path(__file__).resolve().parents[1]
"""The installed ``station`` package (in a checkout, the ``station/`` folder)."""
DEMO_FIXTURE = PACKAGE / "fixtures" / "demo"
"""The bundled recording: ``fixtures/demo`` of the checkout, installed with the package."""
CHECKOUT = PACKAGE.parent
"""The repository root when the station runs from a source checkout."""
TESTS = CHECKOUT / "tests"
"""The test suite: only in a source checkout; a wheel has none."""
SHARED_DATA = CHECKOUT.parent / "shared" / "data"
"""Real reference data (Memorial, probes, Kinect frames, ball photos); absent on a fresh machine."""
