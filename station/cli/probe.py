"""``station ball`` and ``station unwrap``: the ball's outline (and d/R) in a probe image, and a
probe unwrapped into a lat-long environment EXR."""

from __future__ import annotations

import argparse
import logging

import numpy as np

from station.cli.arguments import LENS_HELP, add_input, lens, numbers
from station.core.calibration import Calibration
from station.core.errors import StationError
from station.core.formats import save_versioned
from station.core.frames import Intrinsics
from station.core.imageio import read_image, read_radiance, write_image
from station.core.mirrorball import BallGeometry
from station.core.products import HdrImage
from station.core.timing import time_stage
from station.probe.ballfit import FORMAT, VERSION, find_ball, radius_prior_px
from station.probe.overlay import write_overlay
from station.probe.unwrap import EnvmapSettings, UnwrapStage

__all__ = ["register"]

logger = logging.getLogger(__name__)


def register(commands: argparse._SubParsersAction) -> None:
    bal = commands.add_parser(
        "ball",
        help="fit the mirror ball's outline in a probe image and derive d/R",
        description=(
            "Fit the mirror ball's outline. Pixel coordinates follow OpenCV: the centre of pixel "
            "(column i, row j) is at x = i, y = j, in what is printed and in ball.json."
        ),
    )
    add_input(bal, "--image", "IMAGE", "probe image: EXR/HDR radiance or an 8/16-bit photo", old=True)
    bal.add_argument("--intrinsics", type=lens, help=LENS_HELP)
    bal.add_argument(
        "--size",
        type=numbers(2, "radius_m,distance_m"),
        metavar="RADIUS_M,DISTANCE_M",
        help="the ball's radius and its rough distance from the camera in metres (needs --intrinsics): "
        "the outline's radius in pixels is then kept within 5%% of what they give",
    )
    bal.add_argument("--overlay", help="PNG to write with the fitted outline drawn on the photo, to check it")
    bal.add_argument("--out", help=f"ball.json to write (format {FORMAT!r}, version {VERSION})")
    bal.set_defaults(handler=ball_command)
    unw = commands.add_parser(
        "unwrap", help="unwrap an HDR mirror-ball image into a lat-long environment EXR"
    )
    add_input(unw, "--probe", "PROBE", "HDR probe image (EXR), the size the camera gives", old=True)
    unw.add_argument("--out", required=True, help="environment EXR to write")
    unw.add_argument("--calib", help="calib.json holding the ball geometry and intrinsics")
    unw.add_argument(
        "--ball",
        type=numbers(3, "cx,cy,r"),
        help="ball outline in pixels: cx,cy,r, OpenCV's convention (pixel (i, j) centred at (i, j))",
    )
    unw.add_argument("--intrinsics", type=lens, help=LENS_HELP)
    width = EnvmapSettings().width
    unw.add_argument("--width", type=int, default=width, help="map width (height is half)")
    unw.set_defaults(handler=unwrap_command)


def ball_command(args: argparse.Namespace) -> int:
    pixels = read_image(args.image)[..., :3]
    height, width = pixels.shape[:2]
    intrinsics = None
    if args.intrinsics:
        fx, fy, lens_cx, lens_cy = args.intrinsics
        intrinsics = Intrinsics(fx, fy, lens_cx, lens_cy, width, height)
    prior = None
    if args.size:
        if intrinsics is None:
            raise StationError("--size radius_m,distance_m needs --intrinsics to give a radius in pixels")
        prior = radius_prior_px(intrinsics, *args.size)
    outline = find_ball(pixels, radius_px=prior)
    (cx, cy), (a, b) = outline.centre_px, outline.axes_px
    result = {"image": str(args.image), "pixel_convention": "opencv", **outline.to_dict()}
    print(
        f"ball outline in {args.image}: centre ({cx:.2f}, {cy:.2f}) px, radius {outline.radius_px:.2f} px "
        f"(ellipse {a:.2f} × {b:.2f} px at {outline.angle_deg:.1f}°), edge rms {outline.rms_px:.3f} px "
        f"over {outline.coverage:.0%} of the rim; pixel (i, j) is centred at (i, j), as in OpenCV"
    )
    for warning in outline.warnings:
        logger.warning(warning)
    if intrinsics is not None:
        ball = outline.geometry(intrinsics)
        alpha = np.degrees(ball.blind_cone_half_angle_rad)
        result.update(
            intrinsics=intrinsics.to_dict(), d_over_r=ball.distance_m / ball.radius_m, ball=ball.to_dict()
        )
        print(f"  silhouette half-angle {alpha:.4f}°, so d/R = {result['d_over_r']:.4f} (sin α = R/d)")
    else:
        print("  give --intrinsics fx,fy,cx,cy for d/R")
    if args.overlay:
        write_overlay(args.overlay, pixels, outline)
        print(f"wrote {args.overlay}")
    if args.out:
        save_versioned(args.out, FORMAT, VERSION, result, indent=1)
        print(f"wrote {args.out}")
    return 0


def unwrap_command(args: argparse.Namespace) -> int:
    radiance = read_radiance(args.probe, "probe")
    height, width = radiance.shape[:2]
    if args.calib:
        calibration = Calibration.load(args.calib)
        if calibration.ball is None or calibration.intrinsics is None:
            raise StationError(f"{args.calib} has no ball geometry; give --ball and --intrinsics")
        ball, intrinsics = calibration.ball, calibration.intrinsics
    elif args.ball and args.intrinsics:
        fx, fy, cx, cy = args.intrinsics
        intrinsics = Intrinsics(fx, fy, cx, cy, width, height)
        circle_x, circle_y, radius = args.ball
        ball = BallGeometry.from_image_circle(circle_x, circle_y, radius, intrinsics)
    else:
        raise StationError(
            "station unwrap needs --calib calib.json, or --ball cx,cy,r with --intrinsics fx,fy,cx,cy"
        )
    if args.width < 8 or args.width % 2:
        raise StationError(f"--width {args.width} must be an even number of at least 8")
    none = np.zeros(radiance.shape, bool)
    hdr = HdrImage(radiance, none, none, 0)
    settings = EnvmapSettings(args.width, args.width // 2)
    env, timing = time_stage(
        "unwrap", lambda: UnwrapStage(ball, intrinsics, settings), lambda stage: stage(hdr)
    )
    write_image(args.out, env.radiance)
    print(
        f"unwrapped {width}×{height} (d/R = {ball.distance_m / ball.radius_m:.3g}, blind cone "
        f"{np.degrees(ball.blind_cone_half_angle_rad):.2f}°) into {args.width}×{args.width // 2} {args.out}; "
        f"{(~env.valid).mean():.1%} of texels filled"
    )
    print(timing.describe("unwrap tables"))
    return 0
