"""``station hull`` and ``station fake-rig``: the visual hull of one rig capture, written as a
depth folder, and a simulated rig written as a site's rig folder.

``station hull --rig RIG.json --out DIR`` writes ``NNNNNN_depth.exr`` (metres, in the virtual
camera), ``NNNNNN.png`` (the blended texture, sRGB), ``NNNNNN_mask.png`` and ``camera.xml``
(the virtual camera's lens), so ``files://DIR`` reads the result back as a subject and
``station normals`` and ``station relight`` take its files. The depth is written last: a
folder without it holds no frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from station.cli.arguments import add_input
from station.core.colour import srgb8_exact
from station.core.errors import EndOfStream, StationError
from station.core.imageio import write_image
from station.core.lens_file import write_lens_file
from station.core.registry import BACKENDS
from station.core.uri import Uri
from station.drivers.fake_rig import FakeRig, write_rig_folder
from station.loop.hull_source import open_hull
from station.subject.hull.silhouettes import SILHOUETTE_METHODS

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    hull = commands.add_parser(
        "hull", help="the visual hull of one rig capture: depth, texture and mask in the virtual camera"
    )
    add_input(hull, "--rig", "RIG", "rig file (rig.json: cameras, virtual camera, volume)")
    add_input(hull, "--out", "DIR", "folder to write the depth folder into")
    hull.add_argument("--capture", type=int, default=0, help="which capture of the rig's frame folders")
    hull.add_argument(
        "--method", choices=SILHOUETTE_METHODS.names, help="silhouettes by background subtraction"
    )
    hull.add_argument("--backend", choices=BACKENDS, help="numpy is the float64 reference")
    hull.set_defaults(handler=hull_command)
    fake = commands.add_parser(
        "fake-rig", help="write a simulated rig (rig.json, plates, captures) to try the hull"
    )
    add_input(fake, "--out", "DIR", "rig folder to write")
    fake.add_argument("--views", type=int, default=8, help="cameras on the ring")
    fake.add_argument("--captures", type=int, default=3, help="captures per camera")
    fake.add_argument("--noise", action="store_true", help="sensor noise on the images")
    fake.add_argument("--camouflage", action="store_true", help="backgrounds partly of the subject's colours")
    fake.set_defaults(handler=fake_rig_command)


def hull_command(args: argparse.Namespace) -> int:
    if args.capture < 0:
        raise StationError(f"--capture {args.capture} must be 0 or more")
    options = {key: getattr(args, key) for key in ("method", "backend") if getattr(args, key)}
    label = f"hull://{args.rig}"
    with open_hull(
        Uri(text=label, scheme="hull", target=str(args.rig), params=options, label=label)
    ) as subject:
        try:
            for _ in range(args.capture + 1):  # the stage sees every capture: a learned model learns
                frame = subject.read()
        except EndOfStream:
            raise StationError(
                f"{args.rig}'s frame folders hold fewer than {args.capture + 1} captures"
            ) from None
    out = Path(args.out)
    name = f"{frame.sequence:06d}"
    write_lens_file(out / "camera.xml", frame.intrinsics)
    write_image(out / f"{name}.png", srgb8_exact(frame.texture_rgb))
    write_image(out / f"{name}_mask.png", frame.mask.astype(np.uint8) * 255)
    write_image(out / f"{name}_depth.exr", frame.depth_m.astype(np.float32))
    times = "  ".join(f"{stage} {ms:.1f}" for stage, ms in subject.stage.times_ms.items())
    k, views = frame.intrinsics, len(subject.stage.rig.cameras)
    print(
        f"hull of capture {args.capture} from {views} views: {int(frame.mask.sum())} of {k.width}×{k.height} "
        f"pixels; wrote {out}/{name}_depth.exr, {name}.png, {name}_mask.png, camera.xml"
    )
    run = "the first, OpenCL builds included" if args.capture == 0 else "warm"
    print(f"ms of capture {args.capture} ({run}): {times}")
    return 0


def fake_rig_command(args: argparse.Namespace) -> int:
    fake = FakeRig(views=args.views, noise=args.noise, camouflage=args.camouflage)
    path = write_rig_folder(fake, args.out, captures=args.captures)
    print(f"wrote a simulated rig of {args.views} cameras and {args.captures} captures to {path}")
    return 0
