"""``station record`` leaves nothing behind when it does not finish (issue 16 §2): Ctrl-C,
SIGTERM, a source that fails and a disk that fails at the last step all remove the hidden
work folder, and ``--overwrite`` leaves neither the old folder nor a new one half made."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from station.cli import main
from station.core.errors import EXIT_INTERRUPTED, EXIT_TERMINATED, CameraDisconnected
from station.drivers import fixture
from station.drivers.fake_camera import FakeMirrorBallCamera
from tests.conftest import ROOT
from tests.drivers.hostile_fixtures import TINY_CAMERA, TINY_SUBJECT


def _recording(out: Path) -> subprocess.Popen:
    """A ``station record`` of 300 full-size fake brackets and frames: minutes, unless stopped."""
    argv = [sys.executable, "-m", "station", "record", "--source", "fake://mirrorball?width=360&height=360"]
    argv += ["--source", "fake://subject", "--frames", "300", "--out", str(out)]
    return subprocess.Popen(
        argv,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_interrupt,
    )


def _default_interrupt() -> None:
    """The child's Ctrl-C as a terminal gives it: a suite started in the background by a shell
    without job control inherits SIGINT ignored, and its children would never see one."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_frames(parent: Path, process: subprocess.Popen, limit_s: float = 60) -> None:
    """Until the hidden work folder holds a recorded image (so the recording is under way)."""
    deadline = time.monotonic() + limit_s
    while not any(path.suffix in (".png", ".exr") for path in parent.rglob("*")):
        assert process.poll() is None and time.monotonic() < deadline, "the recording never started"
        time.sleep(0.05)


@pytest.mark.parametrize(
    "signum, code, said",
    [
        (signal.SIGTERM, EXIT_TERMINATED, "station: terminated"),
        (signal.SIGINT, EXIT_INTERRUPTED, "station: interrupted"),
    ],
    ids=["SIGTERM", "SIGINT"],
)
def test_an_interrupted_recording_removes_its_work_folder(tmp_path, signum, code, said):
    """The exit codes are station.entry's: a SIGTERM is a clean stop (0), Ctrl-C 130."""
    process = _recording(tmp_path / "fx")
    _wait_for_frames(tmp_path, process)
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert process.returncode == code, err
    assert err.strip() == said
    assert list(tmp_path.iterdir()) == []


def test_a_source_that_fails_mid_recording_leaves_nothing(tmp_path, monkeypatch, capsys):
    captured = FakeMirrorBallCamera.capture_bracket
    calls = []

    def unplugged(self, *args, **kwargs):
        calls.append(1)
        if len(calls) > 1:
            raise CameraDisconnected("camera unplugged")
        return captured(self, *args, **kwargs)

    monkeypatch.setattr(FakeMirrorBallCamera, "capture_bracket", unplugged)
    out = tmp_path / "fx"
    assert main(["record", "--source", TINY_CAMERA, "--frames", "3", "--out", str(out)]) == 2
    assert "camera unplugged" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_manifest_that_cannot_be_written_leaves_nothing(tmp_path, monkeypatch, capsys):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fixture, "save_versioned", full)
    out = tmp_path / "fx"
    assert main(["record", "--source", TINY_CAMERA, "--frames", "1", "--out", str(out)]) != 0
    assert "No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_overwrite_replaces_the_old_fixture_and_leaves_no_hidden_folder(tmp_path, capsys):
    out = tmp_path / "fx"
    for frames in ("1", "2"):
        argv = ["record", "--source", TINY_CAMERA, "--source", TINY_SUBJECT, "--frames", frames]
        assert main([*argv, "--out", str(out), "--overwrite"]) == 0
    assert [path.name for path in tmp_path.iterdir()] == ["fx"]
    assert main(["replay", "--fixture", str(out)]) == 0
    assert "camera0: 2 brackets" in capsys.readouterr().out
