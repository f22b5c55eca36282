"""Brackets from an exposure cycle: one exposure per frame, the newest frame of each kept."""

from __future__ import annotations

import pytest

from station.core.errors import StationError
from station.drivers.exposure_cycle import ExposureCycle
from station.drivers.fake_camera import FakeMirrorBallCamera

EXPOSURES = (1 / 30, 1 / 480, 1 / 7680, 1 / 122880)


@pytest.fixture(scope="module")
def camera() -> FakeMirrorBallCamera:
    return FakeMirrorBallCamera(width=64, height=64, supersample=1, env_height=32, latency=1, pace=False)


def test_a_camera_one_frame_late_completes_a_bracket_after_one_frame_more_than_it_has_exposures(camera):
    cycle = ExposureCycle(camera, EXPOSURES)
    for _ in range(len(EXPOSURES)):
        cycle.step()
        assert cycle.bracket() is None
    cycle.step()
    bracket = cycle.bracket()
    assert bracket is not None
    assert bracket.exposures_s == pytest.approx(sorted(EXPOSURES), rel=0.02)  # µs steps
    assert cycle.dropped == 1  # the first frame still carried the camera's earlier exposure
    # Each frame came one frame after the last: the window spans four frames, not eight.
    sequences = sorted(f.sequence for f in bracket.frames)
    assert sequences == list(range(sequences[0], sequences[0] + 4))


def test_every_frame_then_renews_one_exposure_of_the_window(camera):
    cycle = ExposureCycle(camera, EXPOSURES)
    for _ in range(len(EXPOSURES) + 1):
        cycle.step()
    before = cycle.bracket()
    frame = cycle.step()
    after = cycle.bracket()
    assert before is not None and after is not None
    kept = {id(f) for f in before.frames}
    assert id(frame) in {id(f) for f in after.frames} and id(frame) not in kept
    assert sum(id(f) in kept for f in after.frames) == len(EXPOSURES) - 1


def test_retargeting_forgets_the_old_window(camera):
    cycle = ExposureCycle(camera, EXPOSURES)
    for _ in range(len(EXPOSURES) + 1):
        cycle.step()
    cycle.retarget((1 / 100, 1 / 1000))
    assert cycle.bracket() is None
    for _ in range(3):
        cycle.step()
    bracket = cycle.bracket()
    assert bracket is not None and bracket.exposures_s == pytest.approx((1 / 1000, 1 / 100), rel=1e-3)


def test_two_exposures_the_camera_applies_as_one_are_refused_in_one_sentence(camera):
    cycle = ExposureCycle(camera, (1 / 30, 1.2e-6, 1.4e-6))  # the fake's shutter: 1 µs steps
    with pytest.raises(StationError, match="already gives; choose exposures further apart"):
        for _ in range(3):
            cycle.step()
