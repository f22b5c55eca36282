"""The telemetry file: a write that fails (a full disk) stops the run with a sentence naming it."""

import errno

import pytest

from station.core.atomic import WriteError
from station.loop.telemetry import Telemetry, status_line


def test_a_failed_telemetry_write_is_a_write_error_naming_the_file(tmp_path, monkeypatch):
    telemetry = Telemetry(tmp_path / "stats.jsonl")

    def full(text: str) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    assert telemetry._file is not None
    monkeypatch.setattr(telemetry._file, "write", full)
    with pytest.raises(WriteError, match=r"cannot write telemetry .*stats.jsonl: No space left on device"):
        telemetry.tick(1.0, 10, {})
    telemetry.close()


def _record(**fields) -> dict:
    base = {"frames": 10, "fps": 30.0, "latency_ms": {"p50": 20.0, "p99": 40.0}, "lights": 128}
    return {**base, "lighting_age_s": 4.2, **fields}


def test_the_status_line_says_when_the_lighting_is_stale_and_site_a_is_not_reachable():
    line = status_line(_record(lighting_stale=True, site_a={"connected": False}))
    assert "lighting 4.2 s old (STALE)" in line and "Site A not reachable" in line
    assert "Site A" not in status_line(_record(site_a={"connected": True}))
    assert "Site A" not in status_line(_record())  # one machine: no link to report
