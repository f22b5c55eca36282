"""``station calibrate``: measure a camera on site and write its ``calib.json``.

Steps: on a live camera, a step test measures the exposure latency (frames that still
show the old exposure after a change) and two brackets at the same exposures give a
photon-transfer estimate of the noise (full well and read noise); then a bracket sweep
is captured (or loaded, for ``files://`` and ``replay://``, whose noise is then measured
per code from the bracket itself, :mod:`station.hdr.noise`), the inverse response is
fitted with the chosen method, the channels are balanced (grey patch or camera's own
balance at mid grey), and ``calib.json`` is written together with a plot of the curves. Where the lens's
intrinsics are known, the ball's outline is fitted on the merged HDR probe (or given by
hand) and its geometry stored too, so the loop can unwrap without a measured distance.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from station.core.calibration import REFERENCE_BAND, Calibration, InverseResponse, Noise, NoiseModel
from station.core.console import ProgressBar, progress
from station.core.errors import StationError
from station.core.frames import Bracket, Intrinsics, check_exposures
from station.core.imageio import write_image
from station.core.mirrorball import BallGeometry
from station.core.plotting import pyplot
from station.drivers.camera import Camera
from station.hdr.merge import merge_reference
from station.hdr.noise import noise_from_bracket
from station.hdr.response import DEFAULT_METHOD, ResponseFit, cross_exposure_consistency, recover_response
from station.probe.ballfit import find_ball
from station.probe.overlay import write_overlay

__all__ = ["calibrate", "estimate_noise", "locate_ball", "measure_latency", "plot_curves"]

CHANNELS = "RGB"
"""The channels the response is fitted for, one by one: the bar's steps during the fit."""


def measure_latency(
    camera: Camera, *, short_s: float, long_s: float, settle: int = 8, window: int = 8
) -> int:
    """Frames after an exposure change that still look like the old exposure (a step test).

    The camera settles at ``short_s``; after switching to ``long_s`` each frame's mean code
    is compared with the two levels; the first frame nearer the new level ends the count.
    """
    camera.set_exposure(short_s)
    for _ in range(settle):
        before = camera.grab()
    camera.set_exposure(long_s)
    means = [float(camera.grab().pixels.mean()) for _ in range(window + settle)]
    low, high = float(before.pixels.mean()), means[-1]
    if high - low < 1.0:
        raise StationError(
            f"the step test from {short_s:.4g} s to {long_s:.4g} s changed the image by under one code; "
            "point the camera at a lit scene"
        )
    for k, mean in enumerate(means):
        if abs(mean - high) < abs(mean - low):
            return k
    raise StationError(f"{camera.source_id} never showed the new exposure within {len(means)} frames")


def estimate_noise(first: Bracket, second: Bracket, response: InverseResponse) -> NoiseModel:
    """Full well and read noise from two brackets of a still scene (the photon-transfer curve).

    For each exposure the difference of the two frames in exposure units has variance
    2 σ²(x) = 2 (a x + b), which a weighted line through binned (x, var) pairs gives;
    with x in fractions of each channel's top exposure (white-balanced channels clip at
    different exposures), full well = 1 / a and read noise = √b / a, in electrons.
    """
    channel = np.arange(3)
    table = response.table / response.table[-1]  # each channel in fractions of its full well
    xs, vs = [], []
    for a, b in zip(first.frames, second.frames, strict=True):
        xa = table[a.pixels.reshape(-1, 3), channel]
        xb = table[b.pixels.reshape(-1, 3), channel]
        usable = (a.pixels.reshape(-1, 3) > 0) & (a.pixels.reshape(-1, 3) < 0.95 * a.max_code)
        mean = 0.5 * (xa + xb)[usable]
        diff = (xa - xb)[usable]
        bins = np.quantile(mean, np.linspace(0, 1, 21))
        which = np.clip(np.digitize(mean, bins) - 1, 0, 19)
        for k in range(20):
            sel = which == k
            if sel.sum() > 50:
                xs.append(mean[sel].mean())
                vs.append(0.5 * diff[sel].var())
    if len(xs) < 3:
        raise StationError("too few well-exposed pixels to estimate the camera's noise")
    slope, intercept = np.polyfit(np.asarray(xs), np.asarray(vs), 1)
    if not slope > 0:
        raise StationError("the noise did not grow with signal; the scene or the camera is not still")
    return NoiseModel(full_well_e=1.0 / slope, read_noise_e=float(np.sqrt(max(intercept, 0.0))) / slope)


def plot_curves(path: str | Path, fit: ResponseFit) -> None:
    """The recovered inverse response of every channel over all its codes, log scale, with axes.

    Each channel's full curve is drawn, the span its data constrained bold; nothing is
    clipped, so a channel scaled far from the others (a colour cast) shows as an offset
    curve. The dotted line is the mid-grey band where the channels are put on one scale.
    """
    plt = pyplot()
    table = fit.response.table
    codes = np.arange(len(table))
    figure, axes = plt.subplots(figsize=(7, 4.5), dpi=110)
    for c, (name, colour) in enumerate(zip("RGB", ("tab:red", "tab:green", "tab:blue"), strict=True)):
        shown = table[:, c] > 0
        axes.plot(codes[shown], table[shown, c], color=colour, lw=1, label=f"{name} (full curve)")
        lo, hi = fit.constrained_codes[c]
        axes.plot(codes[lo : hi + 1], table[lo : hi + 1, c], color=colour, lw=3, alpha=0.7)
    lo_band, hi_band = (f * (len(table) - 1) for f in REFERENCE_BAND)
    axes.axvspan(lo_band, hi_band, color="grey", alpha=0.15, label="mid grey: channels balanced here")
    axes.set_yscale("log")
    axes.set_xlim(0, len(table) - 1)
    axes.set_xlabel(f"code (0–{len(table) - 1})")
    axes.set_ylabel("exposure per code (relative radiance × s, log)")
    axes.set_title(f"{fit.method} inverse response (bold: constrained by data); white: {fit.white}", size=9)
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=8, loc="upper left")
    figure.tight_layout()
    figure.canvas.draw()
    rgb = np.asarray(figure.canvas.buffer_rgba())[..., :3]  # Agg's canvas
    write_image(path, rgb.copy())  # RGB, like every other image the station writes
    plt.close(figure)


def calibrate(
    camera: Camera,
    out: str | Path,
    *,
    method: str = DEFAULT_METHOD,
    grey: tuple[int, int, int, int] | None = None,
    exposures_s: Sequence[float] | None = None,
    lens: tuple[float, float, float, float] | None = None,
    ball_circle: tuple[float, float, float] | None = None,
) -> tuple[Calibration, ResponseFit, tuple[float, float, float]]:
    """Run the whole on-site calibration and write ``out`` and its plot; returns what was written.

    ``lens`` (fx, fy, cx, cy in pixels) defaults to the camera's nominal intrinsics;
    ``ball_circle`` (cx, cy, r in pixels) overrides the outline fit.
    """
    intrinsics = camera.nominal_intrinsics()
    steps = camera.live + 1 + len(CHANNELS) + 1 + (lens is not None or intrinsics is not None) + 1
    sweep = _sweep(camera.default_exposures() if exposures_s is None else exposures_s)
    with progress(steps, "calibrate") as bar:
        bracket, latency = _capture(camera, sweep, bar)
        bar.step(f"fitting {method}, channel {CHANNELS[0]}")
        fit = recover_response(bracket, method, grey=grey, on_channel=lambda c: bar.step(_after(method, c)))
        noise, how = _measure_noise(camera, bracket, fit.response)
        consistency = cross_exposure_consistency(bracket, fit.response)
        quality = {
            **fit.quality(),
            "cross_exposure_rms_stops": [round(v, 5) for v in consistency],
            "noise": how,
        }
        ball = None
        if lens is not None:
            height, width = bracket.frames[0].pixels.shape[:2]
            intrinsics = Intrinsics(*lens, width, height)
        if intrinsics is not None:
            bar.step("locating the ball")
            overlay = Path(out).with_name(Path(out).stem + "_ball.png")
            ball, quality["ball"] = locate_ball(bracket, fit, noise, intrinsics, ball_circle, overlay)
        bar.step(f"writing {out}")
        calibration = Calibration(
            response=fit.response,
            ball=ball,
            intrinsics=intrinsics if ball else None,
            noise=noise,
            method=method,
            quality=quality,
            latency_frames=latency,
            camera_id=camera.source_id,
            date=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            source=f"station calibrate --method {method}",
        )
        calibration.save(out)
        plot_curves(Path(out).with_suffix(".png"), fit)
        bar.step(f"wrote {out}")
    return calibration, fit, consistency


def _capture(camera: Camera, sweep: tuple[float, ...], bar: ProgressBar) -> tuple[Bracket, int | None]:
    """The calibration's bracket and, on a live camera, the exposure latency measured first
    (a step test between the sweep's ends), each a step of ``bar``."""
    latency = None
    if camera.live:
        bar.advance(0, "step test: exposure latency")
        latency = measure_latency(camera, short_s=sweep[0], long_s=sweep[-1])
        camera.exposure_latency = latency
        bar.step(f"latency {latency} frames; capturing {len(sweep)} exposures")
    else:
        bar.advance(0, f"capturing {len(sweep)} exposures")
    return camera.capture_bracket(sweep), latency


def _after(method: str, channel: int) -> str:
    """What the bar names once ``channel``'s fit is done: the next channel's fit, or the noise."""
    if channel + 1 < len(CHANNELS):
        return f"fitting {method}, channel {CHANNELS[channel + 1]}"
    return "measuring the noise"


def _measure_noise(camera: Camera, bracket: Bracket, response: InverseResponse) -> tuple[Noise, str]:
    """The camera's noise and how it was found: photon transfer on a live camera (a second
    bracket at the same exposures), else per code from the bracket's own frames."""
    if camera.live:
        model = estimate_noise(bracket, camera.capture_bracket(bracket.exposures_s), response)
        how = f"photon transfer: full well {model.full_well_e:.0f} e-, read {model.read_noise_e:.1f} e-"
        return model, how
    return noise_from_bracket(bracket, response), "per code, from how its consecutive frames disagree"


def _sweep(exposures_s: Sequence[float]) -> tuple[float, ...]:
    """The calibration's exposures, shortest first: at least two, none twice."""
    sweep = tuple(sorted(check_exposures(exposures_s)))
    if len(set(sweep)) != len(sweep):
        raise StationError(f"the sweep {list(sweep)} lists an exposure time twice")
    if len(sweep) < 2:
        raise StationError(f"calibration needs at least two exposures, not {len(sweep)}")
    return sweep


def locate_ball(
    bracket: Bracket,
    fit: ResponseFit,
    noise: Noise,
    intrinsics: Intrinsics,
    circle: tuple[float, float, float] | None = None,
    overlay: Path | None = None,
) -> tuple[BallGeometry, dict]:
    """The ball's geometry from its outline in the merged probe, or from a given circle, and a
    record of how it was found for ``calib.json``'s quality section; a fitted outline is drawn
    on the probe at ``overlay`` for a person to check."""
    height, width = bracket.frames[0].pixels.shape[:2]
    if (intrinsics.width, intrinsics.height) != (width, height):
        raise StationError(
            f"the intrinsics are for {intrinsics.width}×{intrinsics.height} "
            f"but the camera gives {width}×{height}"
        )
    if circle is not None:
        ball = BallGeometry.from_image_circle(*circle, intrinsics)
        record = {"how": "given", "centre_px": list(circle[:2]), "radius_px": circle[2]}
    else:
        probe = merge_reference(bracket, fit.response, noise).radiance
        outline = find_ball(probe)
        ball = outline.geometry(intrinsics)
        record = {"how": "fitted", **outline.to_dict()}
        if overlay is not None:
            write_overlay(overlay, probe, outline)
            record["overlay"] = str(overlay)
    return ball, {**record, "d_over_r": round(ball.distance_m / ball.radius_m, 5)}
