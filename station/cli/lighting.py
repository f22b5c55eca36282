"""``station lights``: a lat-long environment EXR reduced to point lights, culled for a material."""

from __future__ import annotations

import argparse

import numpy as np

from station.cli.arguments import add_method, numbers
from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.material import Material
from station.core.products import EnvironmentMap
from station.core.timing import time_stage
from station.drivers.environments import load_environment
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.sampling import SAMPLERS

__all__ = ["read_environment_map", "register"]


def register(commands: argparse._SubParsersAction) -> None:
    defaults = LightsSettings()
    lig = commands.add_parser("lights", help="reduce a lat-long environment EXR to point lights")
    lig.add_argument("--env", required=True, help="lat-long environment map (EXR or HDR, 2:1)")
    add_method(lig, "--method", "light sampler", SAMPLERS, defaults.method)
    lig.add_argument("--count", type=int, default=defaults.count, help="number of lights")
    lig.add_argument("--out", required=True, help="lights.json to write")
    lig.add_argument(
        "--material",
        type=numbers(3, "kd,ks,n"),
        help="cull for this material: lights it cannot show fold into the ambient term "
        "(default: none, no culling)",
    )
    lig.add_argument(
        "--cull-threshold",
        type=float,
        help=f"peak contribution / mean total to keep, with --material (default: {defaults.cull_threshold})",
    )
    lig.add_argument(
        "--point-specular",
        action="store_true",
        help="the lights also carry the specular term (default: a prefiltered map does)",
    )
    lig.add_argument(
        "--sh9", action="store_true", help="store the map's SH9 coefficients for the SH9 diffuse path"
    )
    lig.add_argument(
        "--no-irradiance",
        dest="irradiance",
        action="store_false",
        help="leave out the irradiance map that the default (irradiance) diffuse path of relight reads",
    )
    lig.set_defaults(handler=lights_command)


def read_environment_map(path: str) -> EnvironmentMap:
    """The lat-long environment EXR or HDR at ``path``, every texel valid, refused in one sentence
    where an environment cannot be (not 2:1, NaN, inf or negative radiance: see
    :class:`~station.core.products.EnvironmentMap`)."""
    radiance = load_environment(f"file:{path}")
    height, width = radiance.shape[:2]
    solid = latlong_solid_angles(width, height)
    try:
        return EnvironmentMap(radiance, np.ones((height, width), bool), solid, 0)
    except StationError as exc:
        raise StationError(f"environment {path}: {exc}") from None


def lights_command(args: argparse.Namespace) -> int:
    if args.cull_threshold is not None and args.material is None:
        raise StationError("--cull-threshold needs --material kd,ks,n")
    material = None
    if args.material is not None:
        kd, ks, shininess = args.material
        material = Material(kd=kd, ks=ks, shininess=shininess)
    culling = {} if args.cull_threshold is None else {"cull_threshold": args.cull_threshold}
    settings = LightsSettings(method=args.method, count=args.count, **culling)
    env = read_environment_map(args.env)
    radiance, solid = env.radiance, env.solid_angle_sr
    height, width = solid.shape
    options = {"sh9": args.sh9, "point_specular": args.point_specular, "irradiance": args.irradiance}
    lights, timing = time_stage(
        "lights", lambda: LightsStage(settings, material, **options), lambda stage: stage(env)
    )
    total = (radiance.astype(np.float64) * solid[..., None]).sum(axis=(0, 1))
    kept = lights.power_rgb.sum(axis=0) + 4.0 * np.pi * lights.ambient_rgb
    energy_error = float(np.max(np.abs(kept - total) / np.maximum(total, 1e-300)))
    lights.save(args.out)
    culled = ""
    if material is not None:
        ambient = 4.0 * np.pi * lights.ambient_rgb.sum() / max(total.sum(), 1e-300)
        culled = f" (culled from {lights.sampled}; {ambient:.2%} of the power now ambient)"
    extra = ""
    if lights.irradiance is not None:
        rows = lights.irradiance.shape[0]
        extra = f" and its {2 * rows}×{rows} irradiance map"
    print(
        f"{lights.count} lights{culled} by {args.method} from {width}×{height}; "
        f"energy error {energy_error:.2e}; wrote {args.out}{extra}"
    )
    tables = "the irradiance lobe's spectrum and " if args.irradiance else ""
    print(timing.describe(f"{tables}the sampler's workspace"))
    return 0
