"""``station calibrate`` and ``station merge``: the camera's response on site, and one bracket
merged into an HDR EXR."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from station.cli.arguments import LENS_HELP, add_input, add_method, exposures, grey_patch, lens, numbers
from station.core.calibration import Calibration, InverseResponse
from station.core.errors import StationError
from station.core.frames import check_lens
from station.core.imageio import write_image
from station.core.timing import time_stage
from station.drivers.sources import open_camera
from station.hdr.merge import AUTO, WEIGHTINGS, MergeSettings, MergeStage
from station.hdr.response import DEFAULT_METHOD, RESPONSE_METHODS
from station.loop.calibrate import calibrate

__all__ = ["register"]

logger = logging.getLogger(__name__)


def register(commands: argparse._SubParsersAction) -> None:
    cal = commands.add_parser("calibrate", help="fit the camera response on site and write calib.json")
    add_input(cal, "--camera", "URI", "camera URI (a live camera, files://DIR or replay://DIR)")
    cal.add_argument("--out", required=True, help="calib.json to write (a .png plot goes beside it)")
    add_method(cal, "--method", "response method", RESPONSE_METHODS, DEFAULT_METHOD)
    cal.add_argument("--grey", type=grey_patch, help="neutral patch x,y,w,h in pixels, for white balance")
    cal.add_argument("--exposures", type=exposures, help="sweep times, e.g. 1/1000,1/250,1/60")
    cal.add_argument("--intrinsics", type=lens, help=LENS_HELP)
    cal.add_argument("--ball", type=numbers(3, "cx,cy,r"), help="ball outline by hand: cx,cy,r in pixels")
    cal.set_defaults(handler=calibrate_command)
    mer = commands.add_parser("merge", help="merge one bracket into linear HDR radiance (EXR)")
    add_input(mer, "--camera", "URI", "camera URI to take one bracket from", old=True)
    mer.add_argument("--calib", required=True, help="calib.json, or 'linear' for RAW/linear data")
    mer.add_argument("--out", required=True, help="EXR to write: R,G,B, variance.R/G/B, flag.R/G/B")
    mer.add_argument(
        "--weights",
        choices=(AUTO, *WEIGHTINGS.names),
        default=MergeSettings().weighting,
        help=f"{AUTO}: noise where calib.json measured the noise, else hat; "
        + "; ".join(f"{name} ({WEIGHTINGS[name].reference})" for name in WEIGHTINGS),
    )
    mer.add_argument("--exposures", type=exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    mer.set_defaults(handler=merge_command)


def calibrate_command(args: argparse.Namespace) -> int:
    if args.intrinsics:  # refused now, not after the sweep and the fit (the image's size comes then)
        check_lens(*args.intrinsics)
    with open_camera(args.camera) as camera:
        if args.ball and not args.intrinsics and camera.nominal_intrinsics() is None:
            raise StationError("--ball needs --intrinsics: this camera does not know its lens")
        calibration, fit, consistency = calibrate(
            camera,
            args.out,
            method=args.method,
            grey=args.grey,
            exposures_s=args.exposures,
            lens=args.intrinsics,
            ball_circle=args.ball,
        )
    print(f"calibrated {calibration.camera_id} with {fit.method} from {fit.samples} samples:")
    for c, name in enumerate("RGB"):
        lo, hi = fit.constrained_codes[c]
        print(
            f"  {name}: residual {fit.residual_stops[c]:.4f} stops, "
            f"cross-exposure {consistency[c]:.4f} stops, codes {lo}-{hi} constrained, "
            f"{'monotonic' if fit.monotonic[c] else 'made monotonic'}"
        )
    latency = "not measured" if calibration.latency_frames is None else f"{calibration.latency_frames} frames"
    print(f"  white balance: {fit.white}; exposure latency: {latency}")
    print(f"  noise: {calibration.quality['noise']}")
    ball = calibration.quality.get("ball")
    if ball:
        print(
            f"  ball ({ball['how']}): centre {ball['centre_px']} px, "
            f"radius {ball['radius_px']} px, d/R {ball['d_over_r']} (pixel centres at integers, as OpenCV)"
        )
        for warning in ball.get("warnings", []):
            logger.warning(warning)
        if "overlay" in ball:
            print(f"  outline drawn on the probe for checking: {ball['overlay']}")
    else:
        print("  ball: not located (give --intrinsics to store its geometry)")
    print(f"wrote {args.out} and {Path(args.out).with_suffix('.png')}")
    return 0


def merge_command(args: argparse.Namespace) -> int:
    with open_camera(args.camera) as camera:
        bracket = camera.capture_bracket(args.exposures)
    if args.calib == "linear":
        calibration = Calibration(InverseResponse.linear(bracket.bit_depth), source="linear")
    else:
        calibration = Calibration.load(args.calib)
    settings = MergeSettings(weighting=args.weights)
    hdr, timing = time_stage(
        "merge",
        lambda: MergeStage(calibration.response, calibration.noise, settings),
        lambda stage: stage(bracket),
    )
    assert hdr.variance is not None  # the merge always measures it
    flags = np.where(hdr.saturated, 1.0, np.where(hdr.dark, 2.0, 0.0)).astype(np.float32)
    layers = np.concatenate([hdr.radiance, hdr.variance, flags], axis=-1).astype(np.float32)
    names = ["R", "G", "B", "variance.R", "variance.G", "variance.B", "flag.R", "flag.G", "flag.B"]
    write_image(args.out, layers, names)
    measured = ~(hdr.saturated | hdr.dark)
    span = hdr.radiance[measured]
    print(
        f"merged {len(bracket.frames)} exposures into {args.out} with "
        f"{settings.weighting_for(calibration.noise)} weights: "
        f"{hdr.saturated.mean():.2%} saturated, {hdr.dark.mean():.2%} dark, "
        f"measured radiance {span.min():.4g} to {span.max():.4g}"
        if span.size
        else "nothing measured"
    )
    build = "OpenCL build and " if settings.backend == "opencl" else ""
    print(timing.describe(f"{build}weight tables"))
    return 0
