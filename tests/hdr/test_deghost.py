"""Deghosting in the merge: frames that disagree with the bracket's newest one are left out.

The moving-edge brackets are built here from the fake's true radiance with a dark bar painted
at another x in each frame, through the fake's own sensor model (``expose``), so the truth at
the reference frame's time is known.
"""

from functools import cache

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Bracket, Frame
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.deghost import reference_order
from station.hdr.merge import MergeSettings, MergeStage, merge_reference

PROBE = {"width": 160, "height": 160, "env_height": 128, "supersample": 2}
TWO_STOPS = (1 / 64, 1 / 16, 1 / 4)
BAR_RADIANCE = 0.02
BAR_X = (40, 74, 108)  # per frame, shortest exposure first
BAR_WIDTH = 10
FRAME_TIMES_S = (0.0, 0.067, 0.133)  # four frames apart at 30 fps, the live window's widest


@cache
def bar_camera() -> FakeMirrorBallCamera:
    return FakeMirrorBallCamera(width=160, height=160, env_height=128, supersample=2, bits=10)


def expose(camera: FakeMirrorBallCamera, radiance: np.ndarray, exposure_s: float, rng) -> np.ndarray:
    """Codes for ``radiance`` (H, W, 3) through the fake's sensor model: sensitivity · balance ·
    exposure, shot and read noise, gain, clipping, its filmic response, rounding."""
    t = camera.truth
    x = np.float32(exposure_s) * (
        (t.sensitivity * t.balance.astype(np.float32)) * radiance.astype(np.float32)
    )
    electrons = x * t.full_well
    noise = np.sqrt(np.maximum(electrons, 0.0)) * rng.standard_normal(x.shape, dtype=np.float32)
    noise += t.read_noise * rng.standard_normal(x.shape, dtype=np.float32)
    x = np.clip(camera.gain * (electrons + noise) / t.full_well, 0.0, 1.0)
    return np.rint(t.response.forward(x) * ((1 << camera.bits) - 1)).astype(np.uint16)


def bar(index: int, shape: tuple[int, ...]) -> np.ndarray:
    """(H, W) bool: where frame ``index`` (shortest first) has the bar."""
    mask = np.zeros(shape[:2], bool)
    mask[:, BAR_X[index] : BAR_X[index] + BAR_WIDTH] = True
    return mask


def moving_bar_bracket(newest: int, seed: int = 7) -> tuple[FakeMirrorBallCamera, Bracket, np.ndarray]:
    """The camera, a TWO_STOPS bracket whose frame ``newest`` (shortest first) was taken last, with
    the bar elsewhere in each frame, and the true radiance at that frame's time."""
    camera = bar_camera()
    truth = camera.truth.radiance
    rng = np.random.default_rng(seed)
    others = iter(FRAME_TIMES_S[:2])
    frames, radiances = [], []
    for i, exposure_s in enumerate(TWO_STOPS):
        radiance = np.where(bar(i, truth.shape)[..., None], np.float32(BAR_RADIANCE), truth)
        taken_s = FRAME_TIMES_S[2] if i == newest else next(others)
        sequence = 100 + FRAME_TIMES_S.index(taken_s)
        frames.append(
            Frame(expose(camera, radiance, exposure_s, rng), 10, exposure_s, 1.0, taken_s, sequence, "bar")
        )
        radiances.append(radiance)
    return camera, Bracket.of(frames), radiances[newest]


@pytest.mark.parametrize(
    "options, message",
    [
        ({"deghost": "yes"}, "deghost = 'yes' must be true or false"),
        ({"ghost_sigmas": 0.5}, "ghost_sigmas = 0.5 must be from 1 to 100"),
        ({"ghost_sigmas": float("nan")}, "ghost_sigmas = nan must be a number"),
        ({"ghost_relative": -0.1}, "ghost_relative = -0.1 must be a relative error from 0 to 1"),
        ({"ghost_relative": float("inf")}, "ghost_relative = inf must be"),
        ({"ghost_sigmas": True}, "ghost_sigmas = True must be a number"),
    ],
)
def test_settings_refuse_bad_deghosting_values_in_one_sentence(options, message):
    with pytest.raises(StationError, match=message):
        MergeSettings(**options)


def test_the_reference_frame_is_the_newest_and_the_rest_follow_by_time():
    def frame(exposure_s, taken_s, sequence):
        return Frame(np.zeros((2, 2, 3), np.uint16), 10, exposure_s, 1.0, taken_s, sequence, "t")

    # Frames are held shortest first: 1/64 s (index 0), 1/16 s (1), 1/4 s (2).
    bracket = Bracket.of([frame(1 / 4, 0.0, 1), frame(1 / 64, 0.2, 3), frame(1 / 16, 0.1, 2)])
    assert reference_order(bracket) == (0, 1, 2)
    bracket = Bracket.of([frame(1 / 4, 0.2, 3), frame(1 / 64, 0.0, 1), frame(1 / 16, 0.1, 2)])
    assert reference_order(bracket) == (2, 1, 0)
    tied = Bracket.of([frame(1 / 4, 0.5, 7), frame(1 / 64, 0.5, 9), frame(1 / 16, 0.4, 8)])
    assert reference_order(tied) == (0, 2, 1)  # same time: the larger sequence is the newest


@pytest.mark.parametrize("exposures, seed", [(TWO_STOPS, 0), (TWO_STOPS, 1), (None, 2)])
def test_a_still_scene_is_left_almost_untouched(exposures, seed):
    """The fake with noise, true calibration: under 0.1% of pixels flagged (measured 0 with
    ρ = 0.15; 0.008–0.055% with ρ = 0), and the median error against the true radiance the
    same to 1e-4 (0.0115 for two stops apart, 0.0283 for the default five, three apart)."""
    camera = FakeMirrorBallCamera(**PROBE, bits=10, seed=seed)
    calibration = camera.factory_calibration()
    bracket = camera.capture_bracket(exposures)
    truth = camera.truth.radiance
    errors = []
    for deghost in (False, True):
        settings = MergeSettings(deghost=deghost)
        hdr = merge_reference(bracket, calibration.response, calibration.noise, settings=settings)
        measured = ~(hdr.saturated | hdr.dark) & (truth > 0)
        errors.append(np.median(np.abs(hdr.radiance - truth)[measured] / truth[measured]))
        if deghost:
            assert hdr.ghosted is not None and hdr.ghosted.mean() < 1e-3
        else:
            assert hdr.ghosted is None
    assert abs(errors[1] - errors[0]) < 1e-4, errors


def bar_errors(newest: int, deghost: bool) -> dict[str, float]:
    """The moving bar's merge against the truth at the newest frame's time, where the background
    is bright enough (all channels > 0.1, 5× the bar) for the bar to show: the median |relative
    error| where the bar was in another frame (the ghosts) and where it is in the newest, and
    there the median ratio to the truth (green)."""
    camera, bracket, truth_now = moving_bar_bracket(newest)
    calibration = camera.factory_calibration()
    hdr = merge_reference(
        bracket, calibration.response, calibration.noise, settings=MergeSettings(deghost=deghost)
    )
    bright = camera.truth.radiance.min(axis=-1) > 0.1
    now = bar(newest, truth_now.shape) & bright
    ghosts = np.any([bar(i, truth_now.shape) for i in range(3) if i != newest], axis=0) & ~now & bright
    relative = np.abs(hdr.radiance - truth_now) / truth_now
    return {
        "ghosts": float(np.median(relative[ghosts])),
        "bar": float(np.median(relative[now])),
        "bar ratio": float(np.median(hdr.radiance[now][:, 1] / truth_now[now][:, 1])),
    }


@pytest.mark.parametrize("newest", [2, 1, 0])
def test_a_moving_dark_bar_leaves_no_double_edge(newest):
    """The bar, 0.02 against a background 5–50× brighter, moves 34 px between frames taken
    0.067 s apart. Deghosted, the merge matches the truth at the newest frame's time.

    Measured, median |relative error| before → after, for the newest frame the longest /
    the middle / the shortest: on the ghosts 0.008 → 0.008 (the longest frame's weight
    dominates there) / 0.065 → 0.012 / 0.85 → 0.012; on the bar itself 0.31 → 0.05 / 31 → 0.12
    / 32 → 0.30. Where the bar is dark in the newest frame it contradicts every other frame and
    is kept alone, flagged dark, with its own reading: noisy (0.30) but unbiased (median ratio
    within 10% of 1), where the average had put the background.
    """
    before, after = bar_errors(newest, False), bar_errors(newest, True)
    assert after["ghosts"] < 0.02 and after["bar"] < 0.4 and abs(after["bar ratio"] - 1) < 0.1, after
    assert before["bar"] > 0.25, before
    if newest != 2:
        assert before["ghosts"] > 0.05, before


@pytest.mark.parametrize("newest", [2, 0])
def test_the_bar_appears_once_at_the_newest_frames_position(newest):
    """Column by column over the bright rows, the median merged/true ratio (the truth at the
    newest frame's time) is within 20% of 1 everywhere deghosted; without, the columns of the
    newest frame's bar are off (washed out) and, the newest the shortest, those of the longest
    frame's bar too (a second bar). The flag marks only pixels the bar crossed: 34–69% of the
    bright ones (a frame that is not usable at a pixel, its blue under the floor or a channel
    clipped, is not left out: it never counted there)."""
    camera, bracket, truth_now = moving_bar_bracket(newest)
    calibration = camera.factory_calibration()
    bright = camera.truth.radiance.min(axis=-1) > 0.1
    covered = np.any([bar(i, truth_now.shape) for i in range(3)], axis=0)
    off = {}
    for deghost in (False, True):
        settings = MergeSettings(deghost=deghost)
        hdr = merge_reference(bracket, calibration.response, calibration.noise, settings=settings)
        ratio = hdr.radiance[..., 1] / truth_now[..., 1]
        columns = [
            np.median(ratio[bright[:, x], x]) for x in range(truth_now.shape[1]) if bright[:, x].sum() > 5
        ]
        off[deghost] = {x for x, r in enumerate(columns) if abs(r - 1) > 0.2}
        if deghost:
            assert hdr.ghosted is not None
            assert hdr.ghosted[covered & bright].mean() > 0.3
            assert not hdr.ghosted[~covered].any()
    assert not off[True], sorted(off[True])
    bars_off = {i for i in range(3) if any(BAR_X[i] <= x < BAR_X[i] + BAR_WIDTH for x in off[False])}
    assert newest in bars_off and (newest == 2 or 2 in bars_off), sorted(off[False])


@pytest.mark.parametrize("scale", [0.33, 2.0])
def test_frames_taken_before_a_lighting_change_are_left_out(scale):
    """The sliding window after the light changed: the two older frames saw ``scale`` × today's
    radiance, the newest (the longest) today's. Deghosted, the merge is today's (median error
    0.014, as a still scene's) and not the average (0.30 at 0.33×, 0.13 at 2×)."""
    camera = bar_camera()
    calibration = camera.factory_calibration()
    truth = camera.truth.radiance
    rng = np.random.default_rng(3)
    frames = [
        Frame(expose(camera, truth * (1.0 if i == 2 else scale), t, rng), 10, t, 1.0, 0.067 * i, i, "x")
        for i, t in enumerate(TWO_STOPS)
    ]
    bracket = Bracket.of(frames)
    for deghost, most in ((False, None), (True, 0.02)):
        hdr = merge_reference(
            bracket, calibration.response, calibration.noise, settings=MergeSettings(deghost=deghost)
        )
        measured = ~(hdr.saturated | hdr.dark) & (truth > 0)
        error = np.median(np.abs(hdr.radiance - truth)[measured] / truth[measured])
        if most is None:
            assert error > 0.1
        else:
            assert error < most


def test_a_one_frame_bracket_has_nothing_to_leave_out():
    camera = FakeMirrorBallCamera(width=48, height=48, env_height=32, supersample=1)
    calibration = camera.factory_calibration()
    bracket = camera.capture_bracket((1 / 60,))
    hdr = MergeStage(calibration.response, calibration.noise, MergeSettings(backend="numpy"))(bracket)
    assert hdr.ghosted is not None and not hdr.ghosted.any()
    off = merge_reference(
        bracket, calibration.response, calibration.noise, settings=MergeSettings(deghost=False)
    )
    np.testing.assert_allclose(hdr.radiance, off.radiance, rtol=1e-6)


def test_memorial_is_not_damaged(shared_data):
    """Memorial (film; exposure times off by up to 25%), calibrated as ``station calibrate`` does.
    Its newest frame is the shortest (dark nearly everywhere), so the reference estimate is
    mostly a frame's first codes above the floor, which read up to 2× high. With ρ = 0.15:
    3.4% of pixels flagged, the saturated and dark flags unchanged, the halves' disagreement
    no worse (median 0.147 → 0.147, p95 0.730 → 0.704 stops), and the B/G of frames 7 and 8's
    well-exposed pixels within 7% of the undeghosted merge's (measured −5.4%, −6.2%; R/G ±0.7%).
    """
    from station.core.colour import srgb_to_linear
    from station.drivers.files import FilesCamera
    from station.hdr import subsets
    from station.hdr.noise import noise_from_bracket
    from station.hdr.response import recover_response

    bracket = FilesCamera(str(shared_data / "memorial")).capture_bracket()
    response = recover_response(bracket, "debevec").response
    noise = noise_from_bracket(bracket, response)
    merges = {
        deghost: merge_reference(bracket, response, noise, settings=MergeSettings(deghost=deghost))
        for deghost in (False, True)
    }
    ghosted = merges[True].ghosted
    assert ghosted is not None and ghosted.mean() < 0.05
    for flag in ("saturated", "dark"):
        np.testing.assert_array_equal(getattr(merges[True], flag), getattr(merges[False], flag))
    for middle in (7, 8):
        codes = bracket.frames[middle].pixels
        well = np.all((codes >= 64) & (codes <= 235), axis=-1)
        frame = srgb_to_linear(codes[well] / 255.0)
        balance = {}
        for deghost, hdr in merges.items():
            merged = hdr.radiance[well]
            balance[deghost] = np.array(
                [
                    np.median(merged[:, c] / merged[:, 1]) / np.median(frame[:, c] / frame[:, 1])
                    for c in (0, 2)
                ]
            )
        assert np.all(np.abs(balance[True] / balance[False] - 1) < 0.07), balance
    halves = subsets.subset_disagreement(bracket, response, noise, "noise")  # deghosted: the default
    assert halves[0] <= 0.147 + 0.005 and halves[1] <= 0.730 + 0.005, halves
