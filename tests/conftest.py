"""Shared test fixtures: small fakes, the bundled demo fixture, and the shared real data."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from station.core.checkout import CHECKOUT, SHARED_DATA

ROOT = CHECKOUT

SMALL_CAMERA = "fake://mirrorball?width=96&height=96&env_height=64&supersample=1"
SMALL_SUBJECT = "fake://subject?width=96&height=96"


def run_on_fakes(*walls: str) -> list[str]:
    """``station run`` on the small fakes into ``walls``: the command line without options after them."""
    return [
        "run",
        "--camera",
        SMALL_CAMERA,
        "--subject",
        SMALL_SUBJECT,
        *(f"--wall={wall}" for wall in walls),
    ]


@pytest.fixture(scope="session", autouse=True)
def own_cache_folder(tmp_path_factory: pytest.TempPathFactory):
    """The run's own station cache (``$STATION_CACHE_DIR``): the suite neither reads nor fills
    the user's ~/.cache/station (PoCL keeps its kernel cache where it was); tests that need an
    empty one set their own."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("STATION_CACHE_DIR", str(tmp_path_factory.mktemp("station-cache")))
        yield


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; tests using it skip, saying why, where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared real data not present at {SHARED_DATA}")
    return SHARED_DATA


def run_station(argv: list[str], cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """``python -m station ARGV`` in a fresh process, as a user runs it; output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "station", *argv], capture_output=True, text=True, cwd=cwd, check=False
    )


def start_station_until(argv: list[str], folder: Path, count: int) -> subprocess.Popen:
    """``python -m station ARGV`` in the background (output piped, unbuffered), returned once
    ``folder`` holds ``count`` PNG frames, for a test that then signals or stops it."""
    process = subprocess.Popen(
        [sys.executable, "-m", "station", *argv],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.perf_counter() + 60
    while len(list(folder.glob("frame_*.png"))) < count:
        assert process.poll() is None, process.communicate()[1]
        assert time.perf_counter() < deadline, "no frames after 60 s"
        time.sleep(0.1)
    return process


def counted_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, module: object, name: str):
    """A station cache folder of the test's own (``$XDG_CACHE_HOME/station``) and a list that
    records each call of ``module.name``, the computation the cache spares."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("STATION_CACHE_DIR", raising=False)
    computed: list[tuple] = []
    compute = getattr(module, name)

    def counting(*args):
        computed.append(args)
        return compute(*args)

    monkeypatch.setattr(module, name, counting)
    return tmp_path / "station", computed
