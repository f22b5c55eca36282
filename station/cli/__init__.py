"""The ``station`` command: devices, record, replay, run, demo.

Every failure caused by input (a bad URI, a missing file, a bad config or value) is
printed as one sentence on stderr with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, closing, contextmanager
from pathlib import Path

from station.core.checkout import BENCH, DEMO_FIXTURE
from station.core.errors import StationError

__all__ = ["main"]



class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake as one sentence and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise StationError(f"{message} (see {self.prog} --help)")


def _exposures(text: str) -> list[float]:
    from station.drivers.camera import parse_seconds

    return [parse_seconds(part) for part in text.split(",") if part.strip()]


def _region(text: str) -> tuple[int, int, int, int]:
    parts = text.split(",")
    try:
        x, y, w, h = (int(p) for p in parts)
    except ValueError:
        raise StationError(f"--grey {text!r} is not x,y,w,h in whole pixels") from None
    return x, y, w, h


def _numbers(count: int, form: str):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(part) for part in text.split(","))
        except ValueError:
            values = ()
        if len(values) != count or not all(v == v and abs(v) != float("inf") for v in values):
            raise StationError(f"{text!r} is not {form}")
        return values

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="station", description="Capture station for real-time image-based relighting.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("devices", help="list OpenCL devices, cameras and fake sources")

    rec = sub.add_parser("record", help="record sources into a fixture folder")
    rec.add_argument("sources", nargs="+", metavar="SOURCE", help="source URIs, then the output folder")
    rec.add_argument("--frames", type=int, required=True, help="frames per subject (and brackets per camera)")
    rec.add_argument("--brackets", type=int, help="brackets per camera, when not --frames")
    rec.add_argument("--exposures", type=_exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing folder")

    rep = sub.add_parser("replay", help="check a fixture by reading every frame, and describe it")
    rep.add_argument("fixture", help="fixture folder")
    rep.add_argument("--pace", action="store_true", help="read at the recorded pace")

    run = sub.add_parser("run", help="run the capture-and-relight loop")
    run.add_argument("--config", help="TOML file with options (see station.loop.config)")
    run.add_argument("--camera", help="probe camera URI")
    run.add_argument("--subject", help="subject depth+texture URI")
    run.add_argument(
        "--wall",
        action="append",
        help="wall output URI, repeatable: files:DIR, null:, video:FILE.mp4, http://127.0.0.1:PORT, window:",
    )
    run.add_argument("--frames", type=int, help="stop after N subject frames")
    run.add_argument("--calib", help="calib.json; default: the camera's own, if it has one")
    run.add_argument("--exposures", type=_exposures, help="bracket times, e.g. 1/1000,1/250,1/60")
    run.add_argument("--summary", help="write the run summary JSON here")
    run.add_argument("--telemetry", help="write one JSON line of live stats per second here")

    cal = sub.add_parser("calibrate", help="fit the camera response on site and write calib.json")
    cal.add_argument(
        "--camera", required=True, help="camera URI (a live camera, files://DIR or replay://DIR)"
    )
    cal.add_argument("--out", required=True, help="calib.json to write (a .png plot goes beside it)")
    cal.add_argument("--method", default="debevec", help="debevec (default), mitsunaga or robertson")
    cal.add_argument("--grey", type=_region, help="neutral patch x,y,w,h in pixels, for white balance")
    cal.add_argument("--exposures", type=_exposures, help="sweep times, e.g. 1/1000,1/250,1/60")
    cal.add_argument("--intrinsics", type=_numbers(4, "fx,fy,cx,cy"), help="lens: fx,fy,cx,cy in pixels")
    cal.add_argument("--ball", type=_numbers(3, "cx,cy,r"), help="ball outline by hand: cx,cy,r in pixels")

    bal = sub.add_parser("ball", help="fit the mirror ball's outline in a probe image and derive d/R")
    bal.add_argument("image", help="probe image: EXR/HDR radiance or an 8/16-bit photo")
    bal.add_argument("--intrinsics", type=_numbers(4, "fx,fy,cx,cy"), help="lens: fx,fy,cx,cy in pixels")
    bal.add_argument("--out", help="ball.json to write")

    mer = sub.add_parser("merge", help="merge one bracket into linear HDR radiance (EXR)")
    mer.add_argument("source", metavar="URI", help="camera URI to take one bracket from")
    mer.add_argument("--calib", required=True, help="calib.json, or 'linear' for RAW/linear data")
    mer.add_argument("--out", required=True, help="EXR to write: R,G,B, variance.R/G/B, flag.R/G/B")
    mer.add_argument("--weights", default="noise", help="noise (default) or hat")
    mer.add_argument("--exposures", type=_exposures, help="bracket times, e.g. 1/1000,1/250,1/60")

    unw = sub.add_parser("unwrap", help="unwrap an HDR mirror-ball image into a lat-long environment EXR")
    unw.add_argument("probe", help="HDR probe image (EXR), the size the camera gives")
    unw.add_argument("--out", required=True, help="environment EXR to write")
    unw.add_argument("--calib", help="calib.json holding the ball geometry and intrinsics")
    unw.add_argument("--ball", type=_numbers(3, "cx,cy,r"), help="ball outline in pixels: cx,cy,r")
    unw.add_argument("--intrinsics", type=_numbers(4, "fx,fy,cx,cy"), help="camera intrinsics: fx,fy,cx,cy")
    unw.add_argument("--width", type=int, default=360, help="map width (height is half; default 360)")

    lig = sub.add_parser("lights", help="reduce a lat-long environment EXR to point lights")
    lig.add_argument("--env", required=True, help="lat-long environment map (EXR or HDR, 2:1)")
    lig.add_argument("--method", default="variance-min", help="latlong, rings, median-cut or variance-min")
    lig.add_argument("--count", type=int, default=128, help="number of lights (default 128)")
    lig.add_argument("--out", required=True, help="lights.json to write")
    lig.add_argument(
        "--material",
        type=_numbers(3, "kd,ks,n"),
        help="cull for this material: lights it cannot show fold into the ambient term",
    )
    lig.add_argument(
        "--cull-threshold", type=float, help="peak contribution / mean total to keep (default 0.003)"
    )
    lig.add_argument(
        "--point-specular",
        action="store_true",
        help="the lights also carry the specular term (default: a prefiltered map does)",
    )
    lig.add_argument(
        "--sh9", action="store_true", help="store the map's SH9 coefficients for the SH9 diffuse path"
    )

    nor = sub.add_parser(
        "normals", help="the normal map of a depth image (the paper's normal-map extraction)"
    )
    nor.add_argument(
        "--depth", required=True, help="depth image: EXR in metres, or a uint16 PNG with --depth-scale"
    )
    nor.add_argument(
        "--intrinsics", required=True, type=_numbers(4, "fx,fy,cx,cy"), help="depth camera: fx,fy,cx,cy"
    )
    nor.add_argument(
        "--depth-scale", type=float, default=1.0, help="metres per stored unit (0.001 for millimetres)"
    )
    nor.add_argument("--method", default="four", help="four (default), eight, adaptive or smoothed")
    nor.add_argument(
        "--edge-threshold", type=float, default=0.05, help="relative depth jump that cuts a stencil"
    )
    nor.add_argument("--backend", default="opencl", help="opencl (default) or numpy (the float64 reference)")
    nor.add_argument(
        "--out", required=True, help="EXR to write: X, Y, Z (unit normal, camera frame, towards it) and valid"
    )

    rel = sub.add_parser("relight", help="relight one subject frame with a light set (eq. 4)")
    rel.add_argument("--subject", help="subject URI (its first frame), e.g. fake://subject")
    rel.add_argument("--depth", help="depth image instead of --subject (with --intrinsics)")
    rel.add_argument("--texture", help="texture image for --depth (float: linear; 8/16-bit: sRGB)")
    rel.add_argument("--intrinsics", type=_numbers(4, "fx,fy,cx,cy"), help="depth camera: fx,fy,cx,cy")
    rel.add_argument("--depth-scale", type=float, default=1.0, help="metres per stored depth unit")
    rel.add_argument("--lights", required=True, help="lights.json from station lights")
    rel.add_argument("--env", help="the environment EXR the lights came from (for the prefiltered specular)")
    rel.add_argument("--specular", default="prefiltered", help="prefiltered (default, needs --env) or points")
    rel.add_argument(
        "--material", type=_numbers(3, "kd,ks,n"), default=(1 / 3.141592653589793, 0.05, 20.0), help="kd,ks,n"
    )
    rel.add_argument("--normals", default="four", help="normal method: four, eight, adaptive or smoothed")
    rel.add_argument("--backend", default="opencl", help="opencl (default) or numpy (the float64 reference)")
    rel.add_argument(
        "--view",
        default="perspective",
        help="perspective (default: V per pixel) or orthographic (V along the axis)",
    )
    rel.add_argument("--out", required=True, help="linear EXR to write; a tone-mapped PNG goes beside it")

    rep = sub.add_parser("report", help="error against run time for every approximation, as report.md")
    rep.add_argument("--out", required=True, help="folder for report.md, the CSVs and the plots")
    rep.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for CI)")

    ben = sub.add_parser("bench", help="run a benchmark of the source checkout's bench/ folder")
    ben.add_argument("name", help=f"one of: {', '.join(BENCHMARKS)}")
    ben.add_argument("--repeats", type=int, help="repeats per measurement (each benchmark has its default)")

    demo = sub.add_parser("demo", help="run the loop on the bundled fixture and write a contact sheet")
    demo.add_argument("--config", help="TOML file with options (see station.loop.config)")
    demo.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    demo.add_argument(
        "--fixture", default=str(DEMO_FIXTURE), help="fixture folder (default: the bundled one)"
    )
    demo.add_argument("--frames", type=int, help="stop after N subject frames")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if args.command == "record" and not any(e.startswith("-") for e in extra):
            args.sources += extra  # the output folder may follow --frames N
        elif extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        return COMMANDS[args.command](args)
    except StationError as exc:
        print(f"station: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader (e.g. `| head`) has gone; that is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        where = f" {exc.filename}" if exc.filename else ""
        print(f"station: error: {exc.strerror or exc}{':' if where else ''}{where}", file=sys.stderr)
        return 2


def cmd_devices(args: argparse.Namespace) -> int:
    from station.kernels.device import choose_device, list_devices

    devices = list_devices()
    print("OpenCL devices:")
    if not devices:
        print("  none (no OpenCL platform is installed)")
    else:
        chosen, reason = choose_device(devices, os.environ.get("STATION_CL_DEVICE"))
        for d in devices:
            mark = "*" if d == chosen else " "
            print(f" {mark} {d.describe()}")
        print(f"  (* = used: {reason})")
    from station.drivers.v4l2 import list_v4l2_devices

    video = list_v4l2_devices()
    print("V4L2 cameras:")
    print(
        "\n".join(f"  {uri:28s} {name}" for uri, name in video) if video else "  none found under /dev/video*"
    )
    from station.drivers.usb_devices import list_usb_cameras

    print("USB cameras (UVC and PTP, through pyusb):")
    try:
        cameras = list_usb_cameras()
        print("\n".join(f"  {uri:28s} {kind}" for uri, kind in cameras) if cameras else "  none found")
    except StationError as error:
        print(f"  none listed: {error}")
    print("Simulated sources:")
    print("  fake://mirrorball?env=sky|panels|rainbow|file:PATH   probe camera with ground truth")
    print(
        "  fake://subject?noise=0|1                             512×512 depth + texture of a synthetic user"
    )
    print("  replay://DIR   files://DIR                           recorded fixtures and image folders")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    from station.loop.recording import record

    if len(args.sources) < 2:
        raise StationError("station record needs at least one SOURCE and an output folder")
    *sources, out = args.sources
    path = record(
        sources,
        args.frames,
        out,
        brackets=args.brackets,
        exposures_s=args.exposures,
        overwrite=args.overwrite,
    )
    print(f"recorded {len(sources)} source(s) into {path}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from station.loop.recording import verify_fixture

    for line in verify_fixture(args.fixture, pace=args.pace):
        print(line)
    return 0


def _run(
    config: dict,
    camera_uri: str | None,
    subject_uri: str | None,
    walls: list[str],
    frames: int | None,
    calib: str | None,
    exposures: list[float] | None,
    on_status=None,
    telemetry_path: str | None = None,
):
    from station.core.calibration import Calibration
    from station.drivers.sources import open_camera, open_subject
    from station.loop.config import pipeline_settings
    from station.loop.live import LiveLoop, LoopSettings
    from station.loop.pipeline import Pipeline
    from station.loop.telemetry import Telemetry
    from station.walls import open_wall

    if not camera_uri or not subject_uri:
        raise StationError(
            "station run needs --camera URI and --subject URI (or [run] camera/subject in --config)"
        )
    if not walls:
        raise StationError("station run needs at least one --wall, such as files:out/frames or null:")
    if frames is not None and frames < 1:
        raise StationError(f"--frames {frames} must be at least 1")
    interval = float(config["run"].get("lighting_interval_s", LoopSettings.lighting_interval_s))
    if not (interval >= 0 and math.isfinite(interval)):
        raise StationError(f"lighting_interval_s = {interval} must be a finite number of seconds, 0 or more")
    settings = pipeline_settings(config)
    if "device" in config["kernels"]:
        from station.kernels.device import ENV_VAR

        os.environ.setdefault(ENV_VAR, config["kernels"]["device"])
    with ExitStack() as stack:
        camera = stack.enter_context(open_camera(camera_uri))
        subject = stack.enter_context(open_subject(subject_uri))
        calibration = Calibration.load(calib) if calib else camera.factory_calibration()
        if calibration is None:
            raise StationError(f"{camera_uri} has no calibration of its own; pass --calib calib.json")
        if camera.live and calibration.latency_frames is not None:
            camera.exposure_latency = calibration.latency_frames  # what the step test measured
        pipeline = Pipeline(calibration, settings)
        opened = []
        for text in walls:  # the loop's wall threads close them; these callbacks cover a failed start
            opened.append(open_wall(text))
            stack.callback(opened[-1].close)
        for wall in opened:
            if hasattr(wall, "url"):
                print(f"{wall.name}: open {wall.url} in a browser", file=sys.stderr)
        telemetry = stack.enter_context(closing(Telemetry(telemetry_path, on_status=on_status, log=_final)))
        loop = LiveLoop(
            camera,
            subject,
            opened,
            pipeline,
            LoopSettings(frames=frames, exposures_s=exposures, lighting_interval_s=interval),
            telemetry,
        )
        with _stop_on_sigterm(loop):
            return loop.run()


@contextmanager
def _stop_on_sigterm(loop) -> Iterator[None]:
    """SIGTERM ends the loop as Ctrl-C does: outputs flushed and finalised, exit 0."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame) -> None:
        loop.result.interrupted = True
        loop.stop()

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _status(line: str) -> None:
    """The once-a-second status: rewritten in place on a terminal, one line each in a log."""
    if sys.stderr.isatty():
        print(f"\r{line}\x1b[K", end="", file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def _final(line: str) -> None:
    """A line of its own (a warning, a reconnect, the closing summary), replacing a status
    line left on a terminal."""
    print("\r\x1b[K" * sys.stderr.isatty() + line, file=sys.stderr, flush=True)


def cmd_run(args: argparse.Namespace) -> int:
    from station.loop.config import load_config

    config = load_config(args.config)
    run_cfg = config["run"]

    def option(name: str, key: str | None = None):
        given = getattr(args, name)
        return given if given is not None else run_cfg.get(key or name)

    exposures = option("exposures", "exposures_s")
    result = _run(
        config,
        option("camera"),
        option("subject"),
        option("wall") or [],
        option("frames"),
        option("calib"),
        None if exposures is None else [float(t) for t in exposures],
        on_status=_status,
        telemetry_path=args.telemetry,
    )
    summary = result.summary()
    _final(f"done: {summary['frames']} frames at {summary['fps']} fps; ms per stage {summary['stage_ms']}")
    if args.summary:
        _write_json(args.summary, summary)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from station.loop.config import load_config
    from station.walls.contact_sheet import write_contact_sheet

    fixture = Path(args.fixture)
    if not (fixture / "manifest.json").is_file():
        raise StationError(f"demo fixture {fixture} is missing; regenerate it as the README says")
    out = Path(args.out)
    uri = f"replay://{fixture}"
    result = _run(
        load_config(args.config),
        uri,
        uri,
        [f"files:{out / 'frames'}"],
        args.frames,
        None,
        None,
        on_status=_status,
    )
    if result.last is None:
        raise StationError(f"the fixture {fixture} has no subject frames to relight")
    write_contact_sheet(out / "contact_sheet.png", result.last)
    summary = result.summary()
    _write_json(out / "summary.json", summary)
    _final(
        f"demo: {summary['frames']} frames at {summary['fps']} fps into {out / 'frames'}; "
        f"contact sheet {out / 'contact_sheet.png'}; summary {out / 'summary.json'}"
    )
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from station.drivers.sources import open_camera
    from station.hdr.response import RESPONSE_METHODS
    from station.loop.calibrate import calibrate

    if args.method not in RESPONSE_METHODS:
        raise StationError(f"--method {args.method!r} is not one of {', '.join(RESPONSE_METHODS)}")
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
    ball = calibration.quality.get("ball")
    if ball:
        print(
            f"  ball ({ball['how']}): centre {ball['centre_px']} px, "
            f"radius {ball['radius_px']} px, d/R {ball['d_over_r']}"
        )
    else:
        print("  ball: not located (give --intrinsics to store its geometry)")
    print(f"wrote {args.out} and {Path(args.out).with_suffix('.png')}")
    return 0


def cmd_ball(args: argparse.Namespace) -> int:
    import numpy as np

    from station.core.frames import Intrinsics
    from station.core.imageio import read_image
    from station.probe.ballfit import find_ball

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
        intrinsics = Intrinsics(*args.intrinsics, width, height)
        ball = outline.geometry(intrinsics)
        alpha = np.degrees(ball.blind_cone_half_angle_rad)
        result.update(
            intrinsics=intrinsics.to_dict(), d_over_r=ball.distance_m / ball.radius_m, ball=ball.to_dict()
        )
        print(f"  silhouette half-angle {alpha:.4f}°, so d/R = {result['d_over_r']:.4f} (sin α = R/d)")
    else:
        print("  give --intrinsics fx,fy,cx,cy for d/R")
    if args.out:
        _write_json(args.out, result)
        print(f"wrote {args.out}")
    return 0


def _depth_frame(path: str, scale: float, lens: tuple[float, ...], texture: str | None = None):
    """A SubjectFrame from a depth image (× ``scale`` metres; 0, negative, NaN, inf: none) and an
    optional texture (float: linear; 8/16-bit: sRGB, linearised), white without one."""
    import numpy as np

    from station.core.frames import Intrinsics, SubjectFrame
    from station.core.imageio import read_image

    if not (np.isfinite(scale) and scale > 0):
        raise StationError(f"--depth-scale {scale} must be positive")
    stored = read_image(path)
    depth = stored[..., 0].astype(np.float64) * scale
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    height, width = depth.shape
    albedo = np.ones((height, width, 3), np.float32)
    if texture is not None:
        pixels = read_image(texture)
        if pixels.shape[:2] != (height, width) or pixels.shape[2] < 3:
            raise StationError(f"texture {texture} is not an RGB image of the depth's {width}×{height}")
        albedo = pixels[..., :3].astype(np.float32)
        if np.issubdtype(pixels.dtype, np.integer):
            x = albedo / np.iinfo(pixels.dtype).max
            albedo = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)
    return SubjectFrame(depth, albedo, Intrinsics(*lens, width, height), 0.0, 0, "file")


def cmd_relight(args: argparse.Namespace) -> int:
    import time

    from station.core.imageio import write_image
    from station.core.lightset import LightSet
    from station.core.material import Material
    from station.drivers.environments import load_environment
    from station.drivers.sources import open_subject
    from station.lighting.specular import PhongPrefilter
    from station.subject.normals import NormalsStage
    from station.subject.relight import RelightStage
    from station.subject.tonemap import auto_exposure, tonemap_srgb8

    if bool(args.subject) == bool(args.depth):
        raise StationError(
            "station relight needs --subject URI or --depth FILE (with --intrinsics), not both"
        )
    if args.specular not in ("prefiltered", "points"):
        raise StationError(f"--specular {args.specular!r} is not prefiltered or points")
    if args.specular == "prefiltered" and not args.env:
        raise StationError("--specular prefiltered needs --env env.exr, the map the lights came from")
    if args.subject:
        with open_subject(args.subject) as source:
            frame = source.read()
    else:
        if not args.intrinsics:
            raise StationError("--depth needs --intrinsics fx,fy,cx,cy")
        frame = _depth_frame(args.depth, args.depth_scale, args.intrinsics, args.texture)
    lights = LightSet.load(args.lights)
    kd, ks, shininess = args.material
    material = Material(kd=kd, ks=ks, shininess=shininess)
    specular = None
    if args.specular == "prefiltered" and ks > 0:
        env = load_environment(f"file:{args.env}")
        specular = PhongPrefilter(shininess, env.shape[1], env.shape[0])(env)
    normals = NormalsStage(args.normals, backend=args.backend)(frame)
    stage = RelightStage(material, backend=args.backend, view=args.view)
    stage(frame, normals, lights, specular)  # builds the program; the time below is one frame
    start = time.perf_counter()
    relit = stage(frame, normals, lights, specular)
    elapsed_ms = (time.perf_counter() - start) * 1e3
    write_image(args.out, relit.linear_rgb)
    preview = Path(args.out).with_suffix(".png")
    write_image(preview, tonemap_srgb8(relit.linear_rgb, auto_exposure(relit.linear_rgb, relit.mask)))
    print(
        f"relit {int(relit.mask.sum())} pixels with {lights.count} lights ({args.specular} specular, "
        f"{args.backend}) in {elapsed_ms:.1f} ms; wrote {args.out} and {preview}"
    )
    return 0


BENCHMARKS = {
    "kernels": "opencl_kernels",
    "normals": "normals",
    "lights": "lights",
    "specular": "specular",
    "unwrap": "unwrap",
    "ball": "ball",
    "merge": "merge",
    "response": "response",
    "sources": "fake_sources",
    "loop": "live_loop",
}
"""``station bench NAME`` → ``bench/<file>.py`` in the source checkout."""


def cmd_report(args: argparse.Namespace) -> int:
    from station.report import build_report

    path = build_report(args.out, quick=args.quick)
    print(f"wrote {path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    import subprocess

    if args.name not in BENCHMARKS:
        raise StationError(f"no benchmark {args.name!r}; there are: {', '.join(BENCHMARKS)}")
    script = BENCH / f"{BENCHMARKS[args.name]}.py"
    if not script.is_file():
        raise StationError(
            f"benchmarks live in the source checkout's bench/ folder, and {script} is not there"
        )
    extra = [] if args.repeats is None else ["--repeats", str(args.repeats)]
    return subprocess.run([sys.executable, str(script), *extra], check=False).returncode


def cmd_normals(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from station.core.imageio import write_image
    from station.subject.normals import NORMAL_METHODS, NormalsStage

    if args.method not in NORMAL_METHODS:
        raise StationError(f"--method {args.method!r} is not one of {', '.join(NORMAL_METHODS)}")
    frame = _depth_frame(args.depth, args.depth_scale, args.intrinsics)
    height, width = frame.depth_m.shape
    stage = NormalsStage(args.method, args.edge_threshold, args.backend)
    start = time.perf_counter()
    normals = stage(frame)
    elapsed_ms = (time.perf_counter() - start) * 1e3
    out = np.dstack([np.nan_to_num(normals.normals), normals.valid.astype(np.float32)])
    write_image(args.out, out.astype(np.float32), ["X", "Y", "Z", "valid"])
    print(
        f"normals by {args.method} for {width}×{height}: {int(frame.mask.sum())} pixels with depth, "
        f"{int(normals.valid.sum())} with a normal, in {elapsed_ms:.1f} ms ({args.backend}); wrote {args.out}"
    )
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    import numpy as np

    from station.core.calibration import Calibration, InverseResponse
    from station.core.imageio import write_image
    from station.drivers.sources import open_camera
    from station.hdr.merge import MergeStage

    with open_camera(args.source) as camera:
        bracket = camera.capture_bracket(args.exposures)
    if args.calib == "linear":
        calibration = Calibration(InverseResponse.linear(bracket.bit_depth), source="linear")
    else:
        calibration = Calibration.load(args.calib)
    hdr = MergeStage(calibration.response, calibration.noise, args.weights)(bracket)
    flags = np.where(hdr.saturated, 1.0, np.where(hdr.dark, 2.0, 0.0)).astype(np.float32)
    layers = np.concatenate([hdr.radiance, hdr.variance, flags], axis=-1).astype(np.float32)
    names = ["R", "G", "B", "variance.R", "variance.G", "variance.B", "flag.R", "flag.G", "flag.B"]
    write_image(args.out, layers, names)
    measured = ~(hdr.saturated | hdr.dark)
    span = hdr.radiance[measured]
    print(
        f"merged {len(bracket.frames)} exposures into {args.out}: "
        f"{hdr.saturated.mean():.2%} saturated, {hdr.dark.mean():.2%} dark, "
        f"measured radiance {span.min():.4g} to {span.max():.4g}"
        if span.size
        else "nothing measured"
    )
    return 0


def cmd_unwrap(args: argparse.Namespace) -> int:
    import numpy as np

    from station.core.calibration import Calibration
    from station.core.frames import Intrinsics
    from station.core.imageio import read_image, write_image
    from station.core.mirrorball import BallGeometry
    from station.hdr.merge import HdrImage
    from station.probe.unwrap import UnwrapStage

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
        ball = BallGeometry.from_image_circle(*args.ball, intrinsics)
    else:
        raise StationError(
            "station unwrap needs --calib calib.json, or --ball cx,cy,r with --intrinsics fx,fy,cx,cy"
        )
    if args.width < 8 or args.width % 2:
        raise StationError(f"--width {args.width} must be an even number of at least 8")
    stage = UnwrapStage(ball, intrinsics, args.width, args.width // 2)
    none = np.zeros(radiance.shape, bool)
    env = stage(HdrImage(radiance, none, none, 0))
    write_image(args.out, env.radiance)
    print(
        f"unwrapped {width}×{height} (d/R = {ball.distance_m / ball.radius_m:.3g}, blind cone "
        f"{np.degrees(ball.blind_cone_half_angle_rad):.2f}°) into {args.width}×{args.width // 2} {args.out}; "
        f"{(~env.valid).mean():.1%} of texels filled"
    )
    return 0


def cmd_lights(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from station.core.envmap import latlong_solid_angles
    from station.core.material import Material
    from station.drivers.environments import load_environment
    from station.lighting.culling import CULL_THRESHOLD
    from station.lighting.lights import SAMPLERS, LightsStage
    from station.probe.unwrap import EnvironmentMap

    if args.method not in SAMPLERS:
        raise StationError(f"--method {args.method!r} is not one of {', '.join(SAMPLERS)}")
    if args.cull_threshold is not None and args.material is None:
        raise StationError("--cull-threshold needs --material kd,ks,n")
    material = None
    if args.material is not None:
        kd, ks, shininess = args.material
        material = Material(kd=kd, ks=ks, shininess=shininess)
    radiance = load_environment(f"file:{args.env}")
    height, width = radiance.shape[:2]
    solid = latlong_solid_angles(width, height)
    env = EnvironmentMap(radiance, np.ones((height, width), bool), solid, 0)
    stage = LightsStage(
        args.method,
        args.count,
        sh9=args.sh9,
        material=material,
        cull_threshold=CULL_THRESHOLD if args.cull_threshold is None else args.cull_threshold,
        point_specular=args.point_specular,
    )
    start = time.perf_counter()
    lights = stage(env)
    elapsed_ms = (time.perf_counter() - start) * 1e3
    total = (radiance.astype(np.float64) * solid[..., None]).sum(axis=(0, 1))
    kept = lights.power_rgb.sum(axis=0) + 4.0 * np.pi * lights.ambient_rgb
    energy_error = float(np.max(np.abs(kept - total) / np.maximum(total, 1e-300)))
    lights.save(args.out)
    culled = ""
    if material is not None:
        ambient = 4.0 * np.pi * lights.ambient_rgb.sum() / max(total.sum(), 1e-300)
        culled = f" (culled from {lights.sampled}; {ambient:.2%} of the power now ambient)"
    print(
        f"{lights.count} lights{culled} by {args.method} from {width}×{height} in {elapsed_ms:.1f} ms; "
        f"energy error {energy_error:.2e}; wrote {args.out}"
    )
    return 0


def _write_json(path: str | Path, data: dict) -> None:
    from station.core.imageio import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))


COMMANDS = {
    "devices": cmd_devices,
    "record": cmd_record,
    "replay": cmd_replay,
    "run": cmd_run,
    "demo": cmd_demo,
    "calibrate": cmd_calibrate,
    "merge": cmd_merge,
    "ball": cmd_ball,
    "normals": cmd_normals,
    "bench": cmd_bench,
    "report": cmd_report,
    "relight": cmd_relight,
    "lights": cmd_lights,
    "unwrap": cmd_unwrap,
}
