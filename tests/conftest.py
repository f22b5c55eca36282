"""Shared test fixtures: small fakes, the bundled demo fixture, and the shared real data."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"
DEMO_FIXTURE = ROOT / "fixtures" / "demo"

SMALL_CAMERA = "fake://mirrorball?width=96&height=96&env_height=64&supersample=1"
SMALL_SUBJECT = "fake://subject?width=96&height=96"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; tests using it skip, saying why, where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared real data not present at {SHARED_DATA}")
    return SHARED_DATA
