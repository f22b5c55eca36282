"""Flicker detection, flicker-safe exposures and the averaging window, against known truth.

The frames are made here from the fake camera's true radiance: a lamp (a round blob with a
halo, so that it is well exposed at several exposures) is added to the still sky and its
radiance multiplied by the exact mean of 1 + m sin(ωt + φ) over each frame's window, written
from the integral itself rather than from the module's model; then the fake's sensor model
(sensitivity × balance × exposure, shot and read noise, clip, response, round). Exposures are
cycled one per frame at 30 fps, as the live loop will. Where the fake camera flickers itself
(``flicker_hz``), it is tested too.

``python -m tests.hdr.test_flicker`` prints the detection figures.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Bracket, Frame
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.flicker import (
    FlickerDetector,
    averaged_modulation,
    averaging_window,
    detect_flicker,
    flicker_safe_exposures,
    seen_depth,
)
from station.hdr.flicker_fit import block_ids, modulation_regressors

SIZE = 128
SCENE = {"width": SIZE, "height": SIZE, "env_height": 64, "supersample": 1}
FPS = 30.0
T0_S = 4321.0123
"""The monotonic clock at the first frame: phases are on that clock."""
LAMP = {"centre": (84, 48), "peak": 300.0, "sigma_px": 3.5}
"""A lamp on the ball, ~300× the sky at its centre (well exposed at 8–65 µs, its halo at 0.5–4 ms)."""


def lamp_profile(shape=(SIZE, SIZE), centre=LAMP["centre"], peak=LAMP["peak"], sigma_px=LAMP["sigma_px"]):
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    r2 = (yy - centre[0]) ** 2 + (xx - centre[1]) ** 2
    return (peak * np.exp(-r2 / (2 * sigma_px**2))).astype(np.float32)


def window_mean(start_s: float, exposure_s: float, hz: float, depth: float, phase_rad: float) -> float:
    """(1/T) ∫ from t to t + T of (1 + m sin(ωt′ + φ)) dt′, straight from the integral."""
    omega = 2 * math.pi * hz
    # Phase taken modulo one period first: ω·t is ~3e6 rad on this clock.
    a = 2 * math.pi * ((hz * start_s) % 1.0) + phase_rad
    b = a + omega * exposure_s
    return 1.0 + depth * (math.cos(a) - math.cos(b)) / (omega * exposure_s)


@dataclasses.dataclass
class Stream:
    """Frames of a still scene with a flickering lamp, exposures cycled one per frame."""

    camera: FakeMirrorBallCamera
    hz: float = 100.0
    depth: float = 0.0
    phase_rad: float = 0.7
    lamp: np.ndarray | None = None
    exposures_s: tuple[float, ...] | None = None
    seed: int = 0
    fps: float = FPS

    def __post_init__(self) -> None:
        self.exposures_s = self.exposures_s or self.camera.default_exposures()
        self.rng = np.random.default_rng(self.seed)
        self.response = self.camera.factory_calibration().response

    def frame(self, k: int, exposure_s: float | None = None) -> Frame:
        """Frame k (exposure k mod n, from T0_S + k/fps); ``exposure_s``: exposed at another
        time than the one it is labelled with (a wrong exposure)."""
        t = self.camera.truth
        labelled = self.exposures_s[k % len(self.exposures_s)]
        exposed = labelled if exposure_s is None else exposure_s
        start = T0_S + k / self.fps
        radiance = t.radiance
        if self.lamp is not None:
            factor = window_mean(start, exposed, self.hz, self.depth, self.phase_rad)
            radiance = radiance + (self.lamp * np.float32(factor))[..., None]
        x = np.float32(exposed) * (t.sensitivity * t.balance.astype(np.float32)) * radiance
        electrons = x * t.full_well
        electrons = electrons + np.sqrt(np.maximum(electrons, 0)) * self.rng.standard_normal(
            x.shape, dtype=np.float32
        )
        electrons += t.read_noise * self.rng.standard_normal(x.shape, dtype=np.float32)
        x = np.clip(electrons / t.full_well, 0.0, 1.0)
        codes = np.rint(t.response.forward(x) * 1023).astype(np.uint16)
        return Frame(codes, 10, labelled, 1.0, start, k + 1, "synthetic")

    def frames(self, first: int, count: int) -> list[Frame]:
        return [self.frame(k) for k in range(first, first + count)]


def sliding_bracket(frames: list[Frame], k: int, n: int) -> Bracket:
    """The bracket a sliding window builds at frame k: the latest frame of each of n exposures."""
    return Bracket.of(frames[k - n + 1 : k + 1])


@pytest.fixture(scope="module")
def camera() -> FakeMirrorBallCamera:
    return FakeMirrorBallCamera(**SCENE)


def lamp_truth(lamp: np.ndarray, camera: FakeMirrorBallCamera, grid=(16, 16)):
    """Per block: the lamp's largest share of a pixel's radiance, and the block of its centre."""
    share = lamp / (lamp + camera.truth.radiance[..., 1])
    ids = block_ids(share.shape, grid)
    most = np.zeros(grid[0] * grid[1])
    np.maximum.at(most, ids.ravel(), share.ravel())
    centre = ids[LAMP["centre"]]
    return most.reshape(grid), np.unravel_index(centre, grid)


def phase_error(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


# --- the model ------------------------------------------------------------------------------


def test_the_regressors_give_the_integral_over_the_window():
    rng = np.random.default_rng(3)
    for hz in (100.0, 120.0):
        t = T0_S + rng.uniform(0, 10, 50)
        T = np.exp(rng.uniform(np.log(1e-6), np.log(0.1), 50))
        m, phi = 0.4, rng.uniform(-np.pi, np.pi)
        x = modulation_regressors(t, T, hz)
        ours = 1 + m * (np.cos(phi) * x[:, 0] + np.sin(phi) * x[:, 1])
        want = [window_mean(ti, Ti, hz, m, phi) for ti, Ti in zip(t, T, strict=True)]
        np.testing.assert_allclose(ours, want, atol=1e-9)
    assert seen_depth(1 / 30, 120.0) < 1e-12 and seen_depth(1e-6, 100.0) > 0.9999


# --- detection -----------------------------------------------------------------------------


@pytest.mark.parametrize("hz", [100.0, 120.0])
@pytest.mark.parametrize("depth", [0.1, 0.3])
def test_a_flickering_lamp_is_found_with_its_frequency_depth_and_phase(camera, hz, depth):
    """3 s at 30 fps, 5 exposures 8 µs–1/30 s cycled. 120 Hz is locked to 30 fps (every frame
    the same phase), so only the exposures' different shares of the modulation show it."""
    lamp = lamp_profile()
    stream = Stream(camera, hz=hz, depth=depth, lamp=lamp, seed=int(hz + 100 * depth))
    report = detect_flicker(stream.frames(0, 90), stream.response)
    assert report.flickering and report.frequency_hz == hz
    share, centre = lamp_truth(lamp, camera)
    best = report.best
    assert best is not None and best.flickering[centre]
    assert abs(best.depth[centre] - depth) < 0.15 * depth
    assert phase_error(best.phase_rad[centre], stream.phase_rad) < 0.2
    assert abs(report.depth - depth) < 0.15 * depth
    # Only blocks where the lamp holds a share of some pixel flicker; no daylight block does.
    assert np.all(share[report.mask] > 0.05)
    assert report.mask.sum() <= np.count_nonzero(share > 0.05)
    assert report.pixel_mask()[LAMP["centre"]] and report.pixel_mask().shape == (SIZE, SIZE)


def false_alarms(camera, windows: int, seed: int = 11) -> tuple[int, float]:
    """Windows (3 s each, one report per new bracket of 5) with a flicker-free report, and the
    largest significance seen, on a still scene with noise and the sun at 1e4× the sky."""
    stream = Stream(camera, seed=seed, lamp=lamp_profile())  # a lamp, steady
    detector = FlickerDetector(stream.response)
    detector.add(stream.frames(0, 85))
    alarms, most = 0, 0.0
    for w in range(windows):
        detector.add(stream.frames(85 + 5 * w, 5))
        report = detector.report()
        alarms += report.flickering
        most = max(most, *(float(np.max(f.significance)) for f in report.fits))
    return alarms, most


def test_a_still_scene_raises_no_false_alarm(camera):
    alarms, most = false_alarms(camera, 20)
    assert alarms == 0 and most < 5.0


@pytest.mark.slow
def test_a_still_scene_raises_no_false_alarm_over_100_brackets(camera):
    alarms, most = false_alarms(camera, 100)
    assert alarms == 0 and most < 5.5


def test_the_streaming_detector_is_the_pure_function_over_its_window(camera):
    stream = Stream(camera, hz=100.0, depth=0.2, lamp=lamp_profile(), seed=5)
    frames = stream.frames(0, 130)
    detector = FlickerDetector(stream.response, window_s=3.0)
    for k in range(4, 130):  # overlapping sliding brackets: each frame is counted once
        detector.add(sliding_bracket(frames, k, 5))
    report = detector.report()
    window = [f for f in frames if f.timestamp_s >= frames[-1].timestamp_s - 3.0]
    pure = detect_flicker(window, stream.response)
    assert report.frames == len(window) == 91
    for a, b in zip(report.fits, pure.fits, strict=True):
        np.testing.assert_array_equal(a.significance, b.significance)
        np.testing.assert_array_equal(a.flickering, b.flickering)
    assert detector.report() is report  # cached until a frame is added


def test_too_few_frames_report_nothing_and_bad_input_is_refused(camera):
    stream = Stream(camera)
    report = detect_flicker(stream.frames(0, 3), stream.response)
    assert not report.flickering and report.depth == 0.0 and report.frequency_hz is None
    with pytest.raises(StationError, match="at least one frame"):
        detect_flicker([], stream.response)
    with pytest.raises(StationError, match="positive"):
        FlickerDetector(stream.response, window_s=0.0)


def _fake_flickers() -> bool:
    return any(f.name == "flicker_hz" for f in dataclasses.fields(FakeMirrorBallCamera))


def fake_frames(
    hz: float, depth: float, count: int, seed: int = 3, size: int = SIZE
) -> tuple[FakeMirrorBallCamera, list]:
    """The fake camera's own flickering lamp, exposures cycled one per frame on its scene clock."""
    scene = {**SCENE, "width": size, "height": size}
    camera = FakeMirrorBallCamera(
        **scene, lamp=True, flicker_hz=hz, flicker_depth=depth, pace=False, seed=seed, fps=FPS
    )
    exposures = camera.default_exposures()
    frames = []
    for k in range(count + 1):
        camera.set_exposure(exposures[k % len(exposures)])
        frames.append(camera.grab())
    return camera, frames[1:]  # the first is at the camera's opening exposure


def fake_truth_phase(camera, frames, hz: float) -> float:
    """The fake's lamp is 1 + m sin(2πf t), t its scene time: on the frames' clock, φ = −2πf·epoch."""
    epoch = frames[0].timestamp_s - camera.frame_time(frames[0].sequence - 1)
    return -2 * math.pi * ((hz * epoch) % 1.0)


@pytest.mark.skipif(not _fake_flickers(), reason="the fake camera has no flicker_hz yet")
@pytest.mark.parametrize("hz", [100.0, 120.0])
@pytest.mark.parametrize("depth", [0.1, 0.3])
def test_the_fake_cameras_flickering_lamp_is_found(hz, depth):
    """The fake's lamp is a hard-edged disk (75 px here, 130× the sky), well exposed only at
    65 µs–0.5 ms. At 100 Hz its depth and phase come out; at 120 Hz (locked to 30 fps) only its
    edge pixels see 4 ms, so the depth is a lower bound there."""
    camera, frames = fake_frames(hz, depth, 90)
    report = detect_flicker(frames, camera.factory_calibration().response)
    assert report.flickering and report.frequency_hz == hz
    lamp_pixels, _ = camera.lamp_masks()
    assert np.all(report.pixel_mask(margin_blocks=1)[lamp_pixels])  # the lamp is inside the mask
    assert not report.pixel_mask()[~camera.truth.ball_mask].any()  # nothing off the ball
    if hz == 100.0:
        assert abs(report.depth - depth) < 0.1 * depth
        assert report.phase_rad is not None
        assert phase_error(report.phase_rad, fake_truth_phase(camera, frames, hz)) < 0.15
    else:
        assert 0.4 * depth < report.depth < 1.1 * depth


@pytest.mark.skipif(not _fake_flickers(), reason="the fake camera has no flicker_hz yet")
def test_the_fake_cameras_steady_lamp_raises_no_alarm():
    camera, frames = fake_frames(0.0, 0.3, 90)
    assert not detect_flicker(frames, camera.factory_calibration().response).flickering


# --- exposures and averaging ----------------------------------------------------------------


def test_exposures_of_a_period_or_more_become_whole_periods():
    bracket = (8e-6, 6.5e-5, 5.21e-4, 4.167e-3, 1 / 30)
    at_100 = flicker_safe_exposures(bracket, 100.0, 1e-6, 1.0, 1e-6)
    assert at_100[:4] == bracket[:4]  # shorter than 10 ms: kept
    assert at_100[4] == pytest.approx(0.03)  # 3.33 periods → 3
    at_120 = flicker_safe_exposures(bracket, 120.0, 1e-6, 1.0, 1e-6)
    assert at_120[4] == pytest.approx(1 / 30, abs=1e-6)  # already 4 periods
    for exposure in (*at_100[4:],):
        assert seen_depth(exposure, 100.0) < 1e-9
    # The camera's step: 1/120 s in 0.1 ms steps is 8.3 ms, which still sees < 0.5% of the depth.
    stepped = flicker_safe_exposures((0.009,), 120.0, 1e-6, 1.0, 1e-4)
    assert stepped[0] == pytest.approx(0.0083) and seen_depth(stepped[0], 120.0) < 0.005
    # The camera's limits, and two exposures that would round to one period.
    assert flicker_safe_exposures((0.05,), 100.0, 1e-6, 0.025, 1e-6) == pytest.approx((0.02,))
    assert flicker_safe_exposures((0.012, 0.014), 100.0, 1e-6, 1.0, 1e-6) == pytest.approx((0.01, 0.02))
    assert flicker_safe_exposures((0.015,), 100.0, 0.03, 1.0, 1e-6) == pytest.approx((0.03,))
    with pytest.raises(StationError, match="positive"):
        flicker_safe_exposures((0.01,), 0.0, 1e-6, 1.0, 1e-6)


def brute_force_residual(fps: float, hz: float, n: int, brackets: int) -> float:
    """The largest |mean of sin| over one exposure's frames, over all starting phases."""
    k = np.arange(brackets)
    phases = np.linspace(0, 2 * np.pi, 721)[:, None]
    return float(np.abs(np.sin(phases + 2 * np.pi * hz * n * k / fps).mean(axis=1)).max())


@pytest.mark.parametrize(
    "fps, hz, n, brackets, residual",
    [
        (30.0, 100.0, 4, 3, 0.0),  # 1/3 period a bracket
        (30.0, 100.0, 5, 3, 0.0),  # 2/3
        (30.0, 100.0, 1, 3, 0.0),
        (30.0, 120.0, 4, 1, 1.0),  # locked: nothing helps
        (25.0, 100.0, 5, 1, 1.0),
        (29.97, 120.0, 4, 8, None),  # slowly drifting: no short window cancels it (8 keep least)
    ],
)
def test_the_averaging_window(fps, hz, n, brackets, residual):
    window = averaging_window(fps, hz, n)
    assert window.brackets == brackets
    if residual is not None:
        assert window.residual == pytest.approx(residual, abs=1e-9)
        assert window.cancels == (residual == 0.0)
    else:
        assert not window.cancels and window.residual > 0.9
    for k in (1, 2, 3, 5):
        assert averaged_modulation(fps, hz, n, k) == pytest.approx(
            brute_force_residual(fps, hz, n, k), abs=2e-3
        )


def test_averaging_the_window_cancels_the_flicker_a_short_exposure_sees():
    """100 Hz at 30 fps, 5 exposures: the 65 µs frames of one bracket pulse by about ±depth; their
    mean over the window's 3 brackets is flat (the lamp's exact window means, from the integral)."""
    window = averaging_window(FPS, 100.0, 5).brackets
    means = []
    for start in range(0, 60, 5):  # every 5th frame: one exposure of a 5-exposure cycle
        one = [start + 5 * j for j in range(window)]
        means.append(np.mean([window_mean(T0_S + k / FPS, 6.5e-5, 100.0, 0.3, 0.7) for k in one]))
    singles = [window_mean(T0_S + k / FPS, 6.5e-5, 100.0, 0.3, 0.7) for k in range(0, 60, 5)]
    assert window == 3 and np.ptp(singles) > 0.4 and np.ptp(means) < 1e-3


def figures() -> None:
    """Detection figures: ``python -m tests.hdr.test_flicker``."""
    camera = FakeMirrorBallCamera(**SCENE)
    alarms, most = false_alarms(camera, 100)
    print(f"still scene, 100 windows (one a bracket): {alarms} false alarms, largest z {most:.2f}")
    for hz in (100.0, 120.0):
        for depth in (0.1, 0.3):
            found = 0
            for seed in range(10):
                stream = Stream(camera, hz=hz, depth=depth, lamp=lamp_profile(), seed=seed)
                report = detect_flicker(stream.frames(300 * seed, 90), stream.response)
                found += report.flickering and report.frequency_hz == hz
            print(f"synthetic lamp {hz:g} Hz depth {depth}: detected at {hz:g} Hz in {found}/10 windows")
    if _fake_flickers():
        for hz in (100.0, 120.0):
            for depth in (0.1, 0.3):
                camera_f, frames = fake_frames(hz, depth, 90)
                report = detect_flicker(frames, camera_f.factory_calibration().response)
                print(
                    f"fake camera {hz:g} Hz depth {depth}: {report.frequency_hz} Hz, depth "
                    f"{report.depth:.3f}, z {report.significance:.0f}, {report.mask.sum()} blocks"
                )


if __name__ == "__main__":
    figures()
