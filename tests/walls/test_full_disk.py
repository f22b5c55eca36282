"""A full disk: every wall that writes (files, video), the summary and the demo's contact sheet
stop the run with one sentence and exit code 1, leaving no partial file under its name.

The disk is a 2 MB tmpfs (``mount -t tmpfs``, as root; the tests that need it skip, saying
so, where it cannot be mounted); the injected variants fail the lowest layer instead (PyAV's
muxer, OpenCV's writer that reports nothing), and run everywhere.
"""

from __future__ import annotations

import errno
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import av
import numpy as np
import pytest

from station.core.atomic import WriteError
from station.core.imageio import read_image, write_image
from station.walls import WallFrame, video_writers
from station.walls.video import VideoWall
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT, run_station

DISK_BYTES = 2 * 1024 * 1024
"""The small disk: two 512² PNG + EXR pairs of the fixture fill it."""
FIXTURE = "replay://fixtures/demo?loop=1"


@pytest.fixture
def small_disk(tmp_path) -> Iterator[Path]:
    """A 2 MB tmpfs, mounted for the test and unmounted after it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={DISK_BYTES}", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
        check=False,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a 2 MB tmpfs here (needs root): {mounted.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def _fill(disk: Path, leave_bytes: int) -> None:
    """Take all but ``leave_bytes`` of the disk with a file of its own."""
    free = shutil.disk_usage(disk).free
    (disk / "filler").write_bytes(b"\0" * max(free - leave_bytes, 0))


def _assert_failed_cleanly(done: subprocess.CompletedProcess, disk: Path) -> None:
    """Exit code 1, one sentence naming the file and the full disk, and no partial file."""
    assert done.returncode == 1, done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("station: error:")]
    assert len(errors) == 1 and "Traceback" not in done.stderr, done.stderr
    assert errors[0].startswith("station: error: cannot write ") and "the disk is full" in errors[0]
    files = [path for path in disk.rglob("*") if path.is_file() and path.name != "filler"]
    assert [path for path in files if path.name.startswith(".")] == []  # no temporary file is left
    assert [path for path in files if path.stat().st_size == 0] == []


@pytest.mark.parametrize(
    "wall, leave_bytes",
    [("files:{disk}/frames", DISK_BYTES), ("video:{disk}/x.mp4", 16 * 1024)],
    ids=["files", "video"],
)
def test_a_full_disk_stops_the_run_with_one_sentence_and_exit_1(small_disk, wall, leave_bytes):
    _fill(small_disk, leave_bytes)
    uri = wall.format(disk=small_disk)
    done = run_station(["run", "--camera", FIXTURE, "--subject", FIXTURE, "--wall", uri, "--frames", "300"])
    _assert_failed_cleanly(done, small_disk)
    assert not (small_disk / "x.mp4").exists()  # nothing unplayable is renamed into place


def test_a_summary_that_does_not_fit_is_a_write_error(small_disk):
    _fill(small_disk, 0)
    argv = ["run", "--camera", SMALL_CAMERA, "--subject", SMALL_SUBJECT, "--wall", "null:", "--frames", "2"]
    done = run_station([*argv, "--summary", str(small_disk / "summary.json")])
    _assert_failed_cleanly(done, small_disk)
    assert f"cannot write file {small_disk / 'summary.json'}: the disk is full" in done.stderr


def test_the_demo_on_a_full_disk_leaves_no_partial_frame_sheet_or_summary(small_disk):
    done = run_station(["demo", "--out", str(small_disk / "demo"), "--seconds", "0.2"])
    _assert_failed_cleanly(done, small_disk)


def test_write_image_on_a_full_disk_raises_and_leaves_only_whole_files(small_disk):
    rng = np.random.default_rng(0)
    with pytest.raises(WriteError, match="the disk is full"):
        for index in range(20):  # 2 MB takes two of these PNGs and two EXRs
            pixels = rng.integers(0, 255, (512, 512, 3), dtype=np.uint8)
            write_image(small_disk / f"f{index}.png", pixels)
            write_image(small_disk / f"f{index}.exr", pixels.astype(np.float32))
    assert [path.name for path in small_disk.iterdir() if path.name.startswith(".")] == []
    for path in small_disk.iterdir():
        assert read_image(path).shape == (512, 512, 3)  # every file left is whole


def _frame(index: int, size: int = 64) -> WallFrame:
    rng = np.random.default_rng(index)
    srgb8 = rng.integers(0, 255, (size, size, 3), dtype=np.uint8)
    return WallFrame(index, srgb8 / 255.0, srgb8, np.ones((size, size), bool), index, time.perf_counter())


class _FullMuxer:
    """PyAV's output container as a full disk leaves it: every mux raises ENOSPC."""

    def __init__(self, real: av.container.OutputContainer) -> None:
        self.real = real

    def mux(self, packets: object) -> None:
        raise av.error.OSError(errno.ENOSPC, "No space left on device", self.real.name)

    def close(self) -> None:
        self.real.close()


def test_pyav_failing_mid_video_removes_the_partial_file(tmp_path):
    wall = VideoWall(str(tmp_path / "x.mp4"))
    if wall.backend != "pyav":
        pytest.skip("this PyAV has no H.264 encoder")
    wall.show(_frame(0))
    wall._writer._container = _FullMuxer(wall._writer._container)  # type: ignore[union-attr]
    with pytest.raises(WriteError, match=f"cannot write video {tmp_path / 'x.mp4'}: No space left"):
        wall.show(_frame(1))
    wall.close()
    assert list(tmp_path.iterdir()) == []


class _SilentWriter:
    """cv2.VideoWriter as a full disk leaves it: it takes every frame and says nothing, and
    the file it leaves holds a few bytes."""

    def __init__(self, path: str, *args: object) -> None:
        self.path = Path(path)

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return True

    def write(self, bgr: np.ndarray) -> None:
        pass

    def release(self) -> None:
        self.path.write_bytes(b"RIFF\0\0")

    @staticmethod
    def fourcc(*code: str) -> int:
        return 0


def test_an_opencv_video_cut_short_is_caught_on_close_and_not_renamed(tmp_path, monkeypatch):
    monkeypatch.setattr(video_writers.cv2, "VideoWriter", _SilentWriter)
    wall = VideoWall(str(tmp_path / "x.avi"))
    for index in range(3):
        wall.show(_frame(index))
    with pytest.raises(WriteError, match="does not play its 3 frames"):
        wall.close()
    assert list(tmp_path.iterdir()) == []
