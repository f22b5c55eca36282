"""The figures of a moving Site A, from a simulated timeline against the fake's truth.

- **latency**: for each lamp step, from the step to the first wall frame within 10% of the
  new steady state (the RMS distance to the truth's value before the next step, as a share
  of the step's own size in the truth); a step the wall never reached counts as infinite;
- **excess flicker**: the wall's frame-to-frame change beyond the truth's own change, RMS
  over the subject and the frames, as a share of the truth's RMS;
- **moving nRMSE**: the wall against the truth at each wall frame's time, averaged;
- **ghosting**: in the probe pixels that the occluder covered in some frames of a bracket
  and not in others, against the true radiance of the bracket's newest frame (what the
  lighting should show): the merge's median relative error (noise included: a dark bar
  measured by one frame is noisy), and the share of those pixels off by more than 4 of the
  merge's own σ and 5%, a ghost rather than noise;
- **flicker spread**: across brackets, the relative standard deviation of the merged
  radiance over the lamp's pixels, of the lamp's power in the map the lights came from,
  and the wall's largest frame-to-frame change, from the flicker watch's first report on.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from station.core.colour import LUMINANCE
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.report.dynamics.simulate import Timeline, Update

__all__ = ["WallSeries", "flicker_spread", "ghosting", "latencies", "wall_series"]

SETTLE_S = 0.4
"""A step is measured only with this much of the series after it."""
WITHIN = 0.1
"""A step has reached the wall when the wall is this share of the step from its new state."""


@dataclass(frozen=True)
class WallSeries:
    """The wall and its truth at each wall frame: times (F,), shown and truth (F, M, 3)."""

    times_s: np.ndarray
    shown: np.ndarray
    truth: np.ndarray

    def excess_flicker(self) -> float:
        excess = np.diff(self.shown, axis=0) - np.diff(self.truth, axis=0)
        return float(np.sqrt(np.mean(excess**2)) / np.sqrt(np.mean(self.truth**2)))

    def moving_nrmse(self) -> float:
        error = np.sqrt(np.mean((self.shown - self.truth) ** 2, axis=(1, 2)))
        return float(np.mean(error / np.sqrt(np.mean(self.truth**2, axis=(1, 2)))))

    def largest_change(self) -> float:
        """The wall's largest frame-to-frame RMS change, as a share of its RMS."""
        step = np.sqrt(np.mean(np.diff(self.shown, axis=0) ** 2, axis=(1, 2)))
        return float(step.max() / np.sqrt(np.mean(self.shown**2))) if len(step) else 0.0


def wall_series(
    timeline: Timeline,
    shown: Callable[[Update], np.ndarray],
    truth: Callable[[float], np.ndarray],
    wall_fps: float,
    from_s: float,
) -> WallSeries:
    """The wall frames from ``from_s`` to the end: a frame at τ shows the newest lighting ready
    one wall frame before τ (the time to shade it)."""
    period = 1.0 / wall_fps
    times = np.arange(from_s, timeline.duration_s, period)
    renders: dict[int, np.ndarray] = {}
    frames, truths = [], []
    for at in times:
        update = timeline.shown(at - period)
        if update is None:
            raise ValueError(f"no lighting was ready by {at - period:.3f} s; start the series later")
        key = id(update)
        if key not in renders:
            renders[key] = shown(update)
        frames.append(renders[key])
        truths.append(truth(float(at)))
    return WallSeries(times, np.stack(frames), np.stack(truths))


def latencies(series: WallSeries, steps_s: list[float]) -> list[float]:
    """Seconds from each step to the first wall frame within :data:`WITHIN` of the step of the
    truth (from its value just before the step to its value just before the next); inf for a
    step the wall never reached before the next one. A step without a frame before it, or
    followed by less than :data:`SETTLE_S` of the series, is left out."""
    found = []
    bounds = [*steps_s, series.times_s[-1] + 1e-9]
    for step, following in itertools.pairwise(bounds):
        before = np.flatnonzero(series.times_s < step)
        after = np.flatnonzero((series.times_s >= step) & (series.times_s < following))
        if len(before) == 0 or len(after) == 0 or series.times_s[after[-1]] - step < SETTLE_S:
            continue
        old, new = series.truth[before[-1]], series.truth[after[-1]]
        size = np.sqrt(np.mean((new - old) ** 2))
        distance = np.sqrt(np.mean((series.shown[after] - new) ** 2, axis=(1, 2)))
        reached = np.flatnonzero(distance <= WITHIN * size)
        found.append(float(series.times_s[after[reached[0]]] - step) if len(reached) else math.inf)
    return found


def _luminance(image: np.ndarray) -> np.ndarray:
    return image.astype(np.float64) @ LUMINANCE


def ghosting(timeline: Timeline, camera: FakeMirrorBallCamera) -> tuple[float, float, int]:
    """In the pixels the occluder moved over within each bracket, against the truth of the
    bracket's newest frame: the merge's median relative error, the share of those pixels
    wrong beyond what the merge says of itself (by more than 4 of its own σ and 5%: a ghost,
    not noise), and how many pixels that was."""
    errors, ghosts = [], []
    ball = camera.truth.ball_mask
    for update in timeline.updates:
        frames, hdr = update.bracket.frames, update.lighting.hdr
        covers = np.stack([camera.occluder_coverage(timeline.scene_s(f), f.exposure_s) for f in frames])
        moved = ball & (covers.max(axis=0) - covers.min(axis=0) > 0.05)
        if not moved.any() or hdr is None or hdr.variance is None:
            continue
        newest = max(frames, key=lambda f: (f.timestamp_s, f.sequence))
        truth = _luminance(camera.truth_radiance(timeline.scene_s(newest), newest.exposure_s))[moved]
        merged = _luminance(hdr.radiance)[moved]
        sigma = np.sqrt(hdr.variance[moved].astype(np.float64) @ LUMINANCE**2)
        miss = np.abs(merged - truth)
        errors.append(miss / np.maximum(truth, 1e-6))
        ghosts.append(miss > np.maximum(4.0 * sigma, 0.05 * truth))
    if not errors:
        return float("nan"), float("nan"), 0
    every = np.concatenate(errors)
    return float(np.median(every)), float(np.concatenate(ghosts).mean()), len(every)


def flicker_spread(timeline: Timeline, camera: FakeMirrorBallCamera, from_s: float) -> tuple[float, float]:
    """Relative standard deviation across the updates ready from ``from_s`` on of (the merged
    radiance over the lamp's pixels, the lamp's power in the maps the lights were made from,
    reuses left out)."""
    lamp_pixels, lamp_texels = camera.lamp_masks(timeline.updates[0].lighting.env.radiance.shape[0])
    merged, mapped = [], []
    for update in (u for u in timeline.updates if u.ready_s >= from_s):
        lighting = update.lighting
        if lighting.hdr is not None:
            merged.append(_luminance(lighting.hdr.radiance)[lamp_pixels].mean())
        if not lighting.reused:  # a reuse shows the map it keeps again
            env = lighting.env
            mapped.append((_luminance(env.radiance) * env.solid_angle_sr)[lamp_texels].sum())

    def spread(values: list[float]) -> float:
        array = np.asarray(values)
        return float(array.std() / array.mean()) if len(array) > 1 and array.mean() > 0 else float("nan")

    return spread(merged), spread(mapped)
