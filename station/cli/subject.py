"""``station normals`` and ``station relight``: a depth image's normal map, and one subject frame
relit with a light set (eq. 4)."""

from __future__ import annotations

import argparse
import functools
from pathlib import Path

import numpy as np

from station.cli.arguments import LENS_HELP, add_method, lens, numbers
from station.cli.lighting import read_environment_map
from station.core.errors import StationError
from station.core.imageio import write_image
from station.core.lightset import MAX_LIGHTS, LightSet
from station.core.material import Material
from station.core.registry import BACKENDS
from station.core.timing import StageTiming, time_stage
from station.drivers.depth_image import read_depth_frame
from station.lighting.specular import PhongPrefilter
from station.loop.subjects import open_subject
from station.subject.normals import NORMAL_METHODS, NormalsSettings, NormalsStage
from station.subject.phong import SPECULAR_PATHS, VIEW_MODELS
from station.subject.relight import RelightSettings, RelightStage
from station.subject.tonemap import auto_exposure, tonemap_srgb8

__all__ = ["register"]

DEPTH_SCALE_HELP = (
    "metres per stored depth unit, e.g. 0.001 for millimetres; a 16-bit PNG depth image needs it, "
    "an EXR is read as metres without it"
)
"""The help of both ``--depth-scale`` options; it says what leaving it out means, so the help shows
no default (the formatter shows none for an option whose default is None)."""
PREVIEWS = (".png", ".jpg", ".jpeg")
"""--out suffixes that get the tone-mapped sRGB image (8-bit) rather than linear data."""


def register(commands: argparse._SubParsersAction) -> None:
    _register_normals(commands)
    _register_relight(commands)


def _register_normals(commands: argparse._SubParsersAction) -> None:
    normals = NormalsSettings()
    nor = commands.add_parser(
        "normals", help="the normal map of a depth image (the paper's normal-map extraction)"
    )
    nor.add_argument(
        "--depth", required=True, help="depth image: EXR in metres, or a uint16 PNG with --depth-scale"
    )
    nor.add_argument("--intrinsics", required=True, type=lens, help=f"depth camera: {LENS_HELP}")
    nor.add_argument("--depth-scale", type=float, help=DEPTH_SCALE_HELP)
    nor.add_argument("--mask", help="mask image of the subject (white, above half range, = subject)")
    add_method(nor, "--method", "normal method", NORMAL_METHODS, normals.method)
    nor.add_argument(
        "--edge-threshold",
        type=float,
        default=normals.edge_threshold,
        help="relative depth jump that cuts a stencil",
    )
    nor.add_argument(
        "--backend", choices=BACKENDS, default=normals.backend, help="numpy is the float64 reference"
    )
    nor.add_argument(
        "--out", required=True, help="EXR to write: X, Y, Z (unit normal, camera frame, towards it) and valid"
    )
    nor.set_defaults(handler=normals_command)


def _register_relight(commands: argparse._SubParsersAction) -> None:
    normals, relight, material = NormalsSettings(), RelightSettings(), Material()
    rel = commands.add_parser("relight", help="relight one subject frame with a light set (eq. 4)")
    rel.add_argument("--subject", help="subject URI (its first frame), e.g. fake://subject")
    rel.add_argument("--depth", help="depth image instead of --subject (with --intrinsics)")
    rel.add_argument("--texture", help="texture image for --depth (float: linear; 8/16-bit: sRGB)")
    rel.add_argument("--intrinsics", type=lens, help=f"depth camera for --depth: {LENS_HELP}")
    rel.add_argument("--depth-scale", type=float, help=DEPTH_SCALE_HELP)
    rel.add_argument("--mask", help="mask image for --depth (white, above half range, = subject)")
    rel.add_argument("--lights", required=True, help="lights.json from station lights")
    rel.add_argument(
        "--max-lights",
        type=int,
        default=MAX_LIGHTS,
        help="refuse a light set with more lights than this (each costs time in every frame)",
    )
    rel.add_argument("--env", help="the environment EXR the lights came from (for the prefiltered specular)")
    rel.add_argument(
        "--specular", choices=SPECULAR_PATHS.names, default=relight.specular, help="prefiltered needs --env"
    )
    rel.add_argument(
        "--material",
        type=numbers(3, "kd,ks,n"),
        default=(material.kd, material.ks, material.shininess),
        help="kd,ks,n",
    )
    add_method(rel, "--normals", "normal method", NORMAL_METHODS, normals.method)
    rel.add_argument(
        "--backend", choices=BACKENDS, default=relight.backend, help="numpy is the float64 reference"
    )
    rel.add_argument(
        "--view", choices=VIEW_MODELS, default=relight.view, help="V per pixel, or along the axis"
    )
    rel.add_argument(
        "--out",
        required=True,
        help="EXR: linear, with a tone-mapped PNG beside it; PNG or JPEG: the tone-mapped sRGB image only",
    )
    rel.set_defaults(handler=relight_command)


def normals_command(args: argparse.Namespace) -> int:
    if Path(args.out).suffix.lower() != ".exr":
        raise StationError(f"--out {args.out} must be an EXR: a normal map is float X, Y, Z and valid")
    frame = read_depth_frame(args.depth, args.depth_scale, args.intrinsics, mask=args.mask)
    height, width = frame.depth_m.shape
    settings = NormalsSettings(args.method, args.edge_threshold, args.backend)
    normals, timing = time_stage("normals", lambda: NormalsStage(settings), lambda stage: stage(frame))
    out = np.dstack([np.nan_to_num(normals.normals), normals.valid.astype(np.float32)])
    write_image(args.out, out.astype(np.float32), ["X", "Y", "Z", "valid"])
    print(
        f"normals by {args.method} for {width}×{height}: {int(frame.mask.sum())} pixels with depth, "
        f"{int(normals.valid.sum())} with a normal ({args.backend}); wrote {args.out}"
    )
    print(timing.describe(startup(args.backend)))
    return 0


def relight_command(args: argparse.Namespace) -> int:
    if bool(args.subject) == bool(args.depth):
        raise StationError(
            "station relight needs --subject URI or --depth FILE (with --intrinsics), not both"
        )
    suffix = Path(args.out).suffix.lower()
    if suffix not in (".exr", *PREVIEWS):
        raise StationError(f"--out {args.out} must be an EXR (linear) or a PNG or JPEG (tone-mapped sRGB)")
    if args.subject and (args.mask or args.texture):
        raise StationError("--mask and --texture go with --depth; a --subject source brings its own")
    if args.specular == "prefiltered" and not args.env:
        raise StationError("--specular prefiltered needs --env env.exr, the map the lights came from")
    if args.subject:
        with open_subject(args.subject) as source:
            frame = source.read()
    else:
        if not args.intrinsics:
            raise StationError("--depth needs --intrinsics fx,fy,cx,cy or camera.xml")
        frame = read_depth_frame(args.depth, args.depth_scale, args.intrinsics, args.texture, args.mask)
    lights = LightSet.load(args.lights, args.max_lights)
    kd, ks, shininess = args.material
    material = Material(kd=kd, ks=ks, shininess=shininess)
    timings: list[tuple[StageTiming, str]] = []
    specular = None
    if args.specular == "prefiltered" and ks > 0:
        env = read_environment_map(args.env).radiance
        make = functools.partial(PhongPrefilter, shininess, env.shape[1], env.shape[0])
        specular, timing = time_stage("specular map", make, lambda prefilter: prefilter(env))
        timings.append((timing, "the Phong lobe's spectrum"))
    settings = NormalsSettings(method=args.normals, backend=args.backend)
    normals, timing = time_stage("normals", lambda: NormalsStage(settings), lambda stage: stage(frame))
    timings.append((timing, startup(args.backend)))
    relight = RelightSettings(backend=args.backend, view=args.view)
    relit, timing = time_stage(
        "relight",
        lambda: RelightStage(material, relight),
        lambda stage: stage(frame, normals, lights, specular),
    )
    timings.append((timing, startup(args.backend)))
    tonemapped = tonemap_srgb8(relit.linear_rgb, auto_exposure(relit.linear_rgb, relit.mask))
    if suffix in PREVIEWS:
        write_image(args.out, tonemapped)
        wrote = f"{args.out} (tone-mapped sRGB)"
    else:
        preview = Path(args.out).with_suffix(".png")
        write_image(args.out, relit.linear_rgb)
        write_image(preview, tonemapped)
        wrote = f"{args.out} (linear) and {preview} (tone-mapped sRGB)"
    print(
        f"relit {int(relit.mask.sum())} pixels with {lights.count} lights ({args.specular} specular, "
        f"{args.backend}); wrote {wrote}"
    )
    for timing, what in timings:
        print(timing.describe(what))
    return 0


def startup(backend: str) -> str:
    """What a stage's first call spends beyond its compute, on ``backend``."""
    return "OpenCL build" if backend == "opencl" else "first call"
