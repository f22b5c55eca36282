"""The bracket check against known truth: flicker never discards a good bracket, a wrong or
stale exposure is still caught, and a sliding-window bracket is stale only when nothing in it
is new.

Brackets are built as the live loop will: exposures cycled one per frame at 30 fps, each
bracket the latest frame of each exposure (so consecutive brackets share 4 of 5 frames), and
a flicker detector fed every frame, its report taken twice a second (every 15 frames).

``python -m tests.hdr.test_bracket_check`` prints the discards before and after.
"""

from __future__ import annotations

import dataclasses

import pytest

from station.core.frames import Bracket
from station.drivers.exposure_cycle import ExposureCycle
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.bracket_check import MAX_REPORT_AGE_S, bracket_problem
from station.hdr.flicker import FlickerDetector, detect_flicker
from tests.hdr.test_flicker import SCENE, Stream, _fake_flickers, fake_frames, lamp_profile, sliding_bracket

STALE = "repeats frames of the previous bracket (stale)"


@pytest.fixture(scope="module")
def camera() -> FakeMirrorBallCamera:
    return FakeMirrorBallCamera(**SCENE)


def discards(frames, response, brackets: int = 100, n: int = 5) -> tuple[int, int, int]:
    """(wrong-exposure discards without a flicker report, with one, and brackets checked) over
    ``brackets`` sliding brackets after a 3 s (90-frame) warm-up of the detector."""
    detector = FlickerDetector(response)
    detector.add(frames[:90])
    report = detector.report()
    before = after = 0
    previous = None
    for k in range(90, 90 + brackets):
        bracket = sliding_bracket(frames, k, n)
        detector.add(bracket)  # its one new frame
        if k % 15 == 0:  # a report twice a second
            report = detector.report()
        plain = bracket_problem(bracket, previous, response, window=True)
        aware = bracket_problem(bracket, previous, response, report, window=True)
        assert plain is None or "wrong or stale exposure" in plain
        before += plain is not None
        after += aware is not None
        previous = bracket
    return before, after, brackets


@pytest.mark.parametrize("hz, depth", [(100.0, 0.3), (100.0, 0.1), (120.0, 0.3)])
def test_flicker_discards_no_good_bracket(camera, hz, depth):
    """A lamp flickering 30% at 100 Hz had 61 of 100 good brackets discarded as a wrong exposure:
    its 8 µs and 65 µs frames caught it at different phases. With the report, none is."""
    stream = Stream(camera, hz=hz, depth=depth, lamp=lamp_profile(), seed=21)
    before, after, _ = discards(stream.frames(0, 190), stream.response)
    assert after == 0
    if (hz, depth) == (100.0, 0.3):
        assert before > 30  # the fault this fixes (61 at seed 21)


def test_a_still_scene_passes(camera):
    stream = Stream(camera, lamp=lamp_profile(), seed=4)  # a steady lamp, noise, sun 1e4× the sky
    assert discards(stream.frames(0, 190), stream.response, brackets=40) == (0, 0, 40)


def wrong_exposures_caught(stream: Stream, report, first: int = 100, count: int = 30) -> tuple[int, int]:
    """Brackets with one frame still at the previous exposure of the cycle (off by the whole
    step), each frame position in turn: (caught without the report, caught with it)."""
    exposures = stream.exposures_s
    frames = stream.frames(first - 4, count + 4)
    plain = aware = 0
    for j in range(count):
        bracket = list(frames[j : j + 5])
        i = j % 5
        k = bracket[i].sequence - 1
        wrong = stream.frame(k, exposure_s=exposures[(k - 1) % len(exposures)])
        bracket[i] = dataclasses.replace(bracket[i], pixels=wrong.pixels)
        plain += bracket_problem(Bracket.of(bracket), None, stream.response) is not None
        aware += bracket_problem(Bracket.of(bracket), None, stream.response, report) is not None
    return plain, aware


@pytest.mark.parametrize("hz", [100.0, 120.0])
def test_a_frame_at_the_previous_exposure_is_still_caught(camera, hz):
    stream = Stream(camera, hz=hz, depth=0.3, lamp=lamp_profile(), seed=8)
    report = detect_flicker(stream.frames(10, 90), stream.response)
    assert report.flickering
    assert wrong_exposures_caught(stream, report) == (30, 30)


def test_a_wrong_exposure_in_one_stop_steps_is_caught_where_the_plain_check_catches_it(camera):
    """Five exposures one stop apart (8–128 µs): the lamp dominates every pair, and the flicker
    alone (up to 1.86×) exceeds the 1.5× tolerance. A wrong frame is off by 2× (16× for the
    first, at 128 µs); the report's prediction still tells it, where the scene has the pixels
    to measure it (some pairs have fewer than 64 and are not checked at all)."""
    exposures = tuple(8e-6 * 2**k for k in range(5))
    lamp = lamp_profile(peak=3000.0, sigma_px=5.0)
    steady = Stream(camera, lamp=lamp, exposures_s=exposures, seed=9)
    flicker = Stream(camera, hz=100.0, depth=0.3, lamp=lamp, exposures_s=exposures, seed=9)
    report = detect_flicker(flicker.frames(10, 90), flicker.response)
    assert report.flickering
    plain_steady, _ = wrong_exposures_caught(steady, None)
    _, aware_flicker = wrong_exposures_caught(flicker, report)
    assert aware_flicker >= plain_steady - 1 and plain_steady >= 25
    before, after, _ = discards(flicker.frames(0, 190), flicker.response, brackets=40)
    assert after == 0 and before > 10


def test_a_sliding_bracket_is_stale_only_when_nothing_in_it_is_new(camera):
    stream = Stream(camera, seed=1)
    frames = stream.frames(0, 12)
    first, next_ = sliding_bracket(frames, 5, 5), sliding_bracket(frames, 6, 5)
    assert bracket_problem(next_, first, stream.response, window=True) is None  # shares 4 frames, 1 new
    assert STALE in bracket_problem(next_, first, stream.response)  # a burst may share none
    assert STALE in bracket_problem(first, first, stream.response, window=True)  # handed over again
    # A looped recording (or a camera reopened) numbers its frames afresh: new, not stale.
    restarted = [dataclasses.replace(f, sequence=f.sequence - 100) for f in frames[1:6]]
    assert bracket_problem(Bracket.of(restarted), first, stream.response, window=True) is None


def test_a_report_that_does_not_fit_is_not_used(camera):
    """A report on frames of another size is ignored. One too old to extrapolate its phase
    (> MAX_REPORT_AGE_S) predicts nothing: a pair that only the lamp lights gets the plain
    ratio again (the mask still holds, so a pair with pixels outside it is measured there)."""
    stream = Stream(camera, hz=100.0, depth=0.3, lamp=lamp_profile(), seed=21)
    frames = stream.frames(0, 190)
    report = detect_flicker(frames[:90], stream.response)
    late = [sliding_bracket(frames, k, 5) for k in range(125, 190)]  # > 1 s after the report
    assert all(f.timestamp_s > report.newest_s + MAX_REPORT_AGE_S for f in late[0].frames)
    plain = [bracket_problem(b, None, stream.response) for b in late]
    small = dataclasses.replace(report, shape=(64, 64))
    assert [bracket_problem(b, None, stream.response, small) for b in late] == plain
    aged = [bracket_problem(b, None, stream.response, report) for b in late]
    assert any(aged) and not any("flicker" in p for p in aged if p)
    assert sum(p is not None for p in aged) <= sum(p is not None for p in plain)
    fresh = detect_flicker(frames[100:190], stream.response)
    assert not any(bracket_problem(b, None, stream.response, fresh) for b in late)


@pytest.mark.skipif(not _fake_flickers(), reason="the fake camera has no flicker_hz yet")
@pytest.mark.parametrize("hz", [100.0, 120.0])
def test_the_fake_cameras_flicker_discards_no_good_bracket(hz):
    """The fake's own lamp at 30%, 160² (at 100 Hz: 34 of 100 discarded before)."""
    camera, frames = fake_frames(hz, 0.3, 190, size=160)
    before, after, _ = discards(frames, camera.factory_calibration().response)
    assert after == 0
    if hz == 100.0:
        assert before > 15


def figures() -> None:
    """Wrong-exposure discards of good brackets over 100 sliding brackets, before and after."""
    camera = FakeMirrorBallCamera(**SCENE)
    for hz in (100.0, 120.0):
        for depth in (0.0, 0.1, 0.3):
            stream = Stream(camera, hz=hz, depth=depth, lamp=lamp_profile(), seed=21)
            before, after, n = discards(stream.frames(0, 190), stream.response)
            report = detect_flicker(stream.frames(10, 90), stream.response)
            caught = wrong_exposures_caught(stream, report if report.flickering else None)
            print(
                f"synthetic lamp {hz:g} Hz depth {depth}: good brackets discarded {before}/{n} before, "
                f"{after}/{n} after; wrong exposures caught {caught[0]}/30 before, {caught[1]}/30 after"
            )
    if _fake_flickers():
        for hz in (100.0, 120.0):
            for depth in (0.1, 0.3):
                camera_f, frames = fake_frames(hz, depth, 190, size=160)
                before, after, n = discards(frames, camera_f.factory_calibration().response)
                print(
                    f"fake camera {hz:g} Hz depth {depth}: discarded {before}/{n} before, {after}/{n} after"
                )


if __name__ == "__main__":
    figures()


def test_a_lamp_switched_on_inside_a_sliding_window_is_not_taken_for_a_wrong_exposure():
    camera = FakeMirrorBallCamera(
        width=128, height=128, supersample=1, env_height=64, pace=False, step_at_s=0.3
    )
    response = camera.factory_calibration().response
    cycle = ExposureCycle(camera, (1 / 30, 1 / 480, 1 / 7680, 1 / 122880))
    problems = []
    for _ in range(24):  # 0.8 s: every window across the step, some frames lit and some not
        cycle.step()
        if (bracket := cycle.bracket()) is not None:
            problems.append(bracket_problem(bracket, None, response))
    assert problems and all(problem is None for problem in problems)
