"""A recording wall whose write fails (a full disk) ends the run at once: the loop stops
shading, every other wall closes as usual, and the run raises the WriteError (exit code 1
through the CLI: tests/walls/test_full_disk.py)."""

from __future__ import annotations

import pytest

from station.core.atomic import WriteError
from station.drivers.sources import open_camera, open_subject
from station.walls import WallFrame
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT
from tests.loop.test_live import RecordingWall, _loop


class FullDiskWall(RecordingWall):
    """A recording that fails its third frame, as a disk that fills up does."""

    records_every_frame = True

    def show(self, frame: WallFrame) -> None:
        if len(self.frames) == 2:
            raise WriteError(
                f"cannot write image frame_{frame.index:06d}.png: the disk is full (0 bytes free)"
            )
        super().show(frame)


def test_a_failed_write_stops_the_run_and_is_raised():
    failing, other = FullDiskWall("files:"), RecordingWall("null:")
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(camera, subject, [failing, other], frames=200)
        with pytest.raises(WriteError, match=r"frame_000002\.png: the disk is full"):
            loop.run()
    assert len(failing.frames) == 2 and failing.closed and other.closed
    assert loop.result.frames < 200  # it stopped; it did not shade the remaining frames
    assert loop.result.stopped_by is None  # a failure, not a stop the operator asked for
