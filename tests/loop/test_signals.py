"""Signals are handled from the command's first instruction (station.entry): SIGTERM during
the imports, start-up or the loop exits 0 with nothing half-written; Ctrl-C exits 130. Before,
a SIGTERM in the first ~2.5 s (importing numpy, OpenCV, PyOpenCL) ended the process with −15."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from station.core.imageio import read_image
from tests.conftest import ROOT


def _as_a_terminal() -> None:
    """Ctrl-C as a terminal gives it: a test run in the background inherits SIGINT ignored,
    which Python (and the station) then leave ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stopped_demo(out: Path, signum: int, after_s: float) -> subprocess.CompletedProcess:
    """``python -m station demo --out OUT`` sent ``signum`` ``after_s`` seconds after its start."""
    argv = [sys.executable, "-m", "station", "demo", "--out", str(out), "--seconds", "1"]
    process = subprocess.Popen(
        argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_as_a_terminal
    )
    time.sleep(after_s)
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=120)
    return subprocess.CompletedProcess(argv, process.returncode, stdout, stderr)


def _assert_nothing_half_written(out: Path) -> None:
    """Every file under ``out`` is whole: no temporary file, every image reads, the summary parses."""
    files = [path for path in out.rglob("*") if path.is_file()]
    assert [path for path in files if path.name.startswith(".")] == []
    for path in files:
        if path.suffix in (".png", ".exr"):
            read_image(path)
        elif path.suffix == ".json":
            json.loads(path.read_text())


@pytest.mark.parametrize("after_s", [0.1, 0.5, 1.5])
def test_sigterm_at_any_moment_exits_0_with_nothing_half_written(tmp_path, after_s):
    done = _stopped_demo(tmp_path / "demo", signal.SIGTERM, after_s)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    _assert_nothing_half_written(tmp_path / "demo")


def test_ctrl_c_during_the_imports_exits_130(tmp_path):
    done = _stopped_demo(tmp_path / "demo", signal.SIGINT, 0.3)
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "station: interrupted"
    assert "Traceback" not in done.stderr
