"""The telemetry file: a write that fails (a full disk) stops the run with a sentence naming it."""

import errno

import pytest

from station.core.atomic import WriteError
from station.loop.telemetry import Telemetry


def test_a_failed_telemetry_write_is_a_write_error_naming_the_file(tmp_path, monkeypatch):
    telemetry = Telemetry(tmp_path / "stats.jsonl")

    def full(text: str) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    assert telemetry._file is not None
    monkeypatch.setattr(telemetry._file, "write", full)
    with pytest.raises(WriteError, match=r"cannot write telemetry .*stats.jsonl: No space left on device"):
        telemetry.tick(1.0, 10, {})
    telemetry.close()
