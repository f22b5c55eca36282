"""``station ball`` and ``station unwrap``: the ball's outline (and d/R) in a probe image, and a
probe unwrapped into a lat-long environment EXR."""

from __future__ import annotations

import argparse

import numpy as np

from station.cli.arguments import LENS, numbers
from station.core.calibration import Calibration
from station.core.errors import StationError
from station.core.formats import save_json
from station.core.frames import Intrinsics
from station.core.imageio import read_image, write_image
from station.core.mirrorball import BallGeometry
from station.core.products import HdrImage
from station.probe.ballfit import find_ball
from station.probe.unwrap import EnvmapSettings, UnwrapStage

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    bal = commands.add_parser("ball", help="fit the mirror ball's outline in a probe image and derive d/R")
    bal.add_argument("image", help="probe image: EXR/HDR radiance or an 8/16-bit photo")
    bal.add_argument("--intrinsics", type=numbers(4, LENS), help="lens: fx,fy,cx,cy in pixels")
    bal.add_argument("--out", help="ball.json to write")
    bal.set_defaults(handler=ball_command)
    unw = commands.add_parser(
        "unwrap", help="unwrap an HDR mirror-ball image into a lat-long environment EXR"
    )
    unw.add_argument("probe", help="HDR probe image (EXR), the size the camera gives")
    unw.add_argument("--out", required=True, help="environment EXR to write")
    unw.add_argument("--calib", help="calib.json holding the ball geometry and intrinsics")
    unw.add_argument("--ball", type=numbers(3, "cx,cy,r"), help="ball outline in pixels: cx,cy,r")
    unw.add_argument("--intrinsics", type=numbers(4, LENS), help="camera intrinsics: fx,fy,cx,cy")
    width = EnvmapSettings().width
    unw.add_argument("--width", type=int, default=width, help=f"map width (height is half; default {width})")
    unw.set_defaults(handler=unwrap_command)


def ball_command(args: argparse.Namespace) -> int:
    pixels = read_image(args.image)[..., :3]
    outline = find_ball(pixels)
    (cx, cy), (a, b) = outline.centre_px, outline.axes_px
    result = {"image": str(args.image), **outline.to_dict()}
    print(
        f"ball outline in {args.image}: centre ({cx:.2f}, {cy:.2f}) px, radius {outline.radius_px:.2f} px "
        f"(ellipse {a:.2f} × {b:.2f} px at {outline.angle_deg:.1f}°), edge rms {outline.rms_px:.3f} px "
        f"over {outline.coverage:.0%} of the rim"
    )
    if args.intrinsics:
        height, width = pixels.shape[:2]
        fx, fy, lens_cx, lens_cy = args.intrinsics
        intrinsics = Intrinsics(fx, fy, lens_cx, lens_cy, width, height)
        ball = outline.geometry(intrinsics)
        alpha = np.degrees(ball.blind_cone_half_angle_rad)
        result.update(
            intrinsics=intrinsics.to_dict(), d_over_r=ball.distance_m / ball.radius_m, ball=ball.to_dict()
        )
        print(f"  silhouette half-angle {alpha:.4f}°, so d/R = {result['d_over_r']:.4f} (sin α = R/d)")
    else:
        print("  give --intrinsics fx,fy,cx,cy for d/R")
    if args.out:
        save_json(args.out, result, indent=1)
        print(f"wrote {args.out}")
    return 0


def unwrap_command(args: argparse.Namespace) -> int:
    radiance = read_image(args.probe, np.float32)[..., :3]
    height, width = radiance.shape[:2]
    if not np.all(np.isfinite(radiance)):
        raise StationError(f"probe {args.probe} holds NaN or inf pixels")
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
    stage = UnwrapStage(ball, intrinsics, EnvmapSettings(args.width, args.width // 2))
    none = np.zeros(radiance.shape, bool)
    env = stage(HdrImage(radiance, none, none, 0))
    write_image(args.out, env.radiance)
    print(
        f"unwrapped {width}×{height} (d/R = {ball.distance_m / ball.radius_m:.3g}, blind cone "
        f"{np.degrees(ball.blind_cone_half_angle_rad):.2f}°) into {args.width}×{args.width // 2} {args.out}; "
        f"{(~env.valid).mean():.1%} of texels filled"
    )
    return 0
