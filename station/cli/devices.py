"""``station devices``: the OpenCL devices (the one used starred), cameras, fake sources and file sources."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

from station.core.errors import StationError
from station.drivers.realsense import list_realsense_cameras
from station.drivers.usb_devices import list_usb_cameras
from station.drivers.v4l2 import list_v4l2_devices
from station.kernels.device import ENV_VAR, choose_device, list_devices

__all__ = ["register"]


def register(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("devices", help="list OpenCL devices, cameras and fake sources")
    parser.set_defaults(handler=devices)


def devices(args: argparse.Namespace) -> int:
    found = list_devices()
    print("OpenCL devices:")
    if not found:
        print("  none (no OpenCL platform is installed)")
    else:
        chosen, reason = choose_device(found, os.environ.get(ENV_VAR))
        for d in found:
            print(f" {'*' if d == chosen else ' '} {d.describe()}")
        print(f"  (* = used: {reason})")
    video = list_v4l2_devices()
    print("V4L2 cameras:")
    print(
        "\n".join(f"  {uri:28s} {name}" for uri, name in video) if video else "  none found under /dev/video*"
    )
    _cameras("USB cameras (UVC and PTP, through pyusb):", list_usb_cameras)
    _cameras("RealSense cameras (depth and colour, through librealsense):", list_realsense_cameras)
    rows = {
        "Simulated sources:": (
            ("fake://mirrorball?env=sky|panels|rainbow|file:PATH", "probe camera with ground truth"),
            ("fake://subject?noise=0|1", "512×512 depth + texture of a synthetic user"),
            ("hull://fake?views=8", "the visual hull of a simulated camera rig"),
        ),
        "Files:": (
            ("replay://DIR", "recorded fixtures (cameras, subjects, lighting)"),
            ("files://DIR", "bracket images, or depth frames as a subject"),
            ("hull://RIG.json", "the visual hull of a calibrated rig's captures"),
        ),
    }
    for heading, sources in rows.items():
        print(heading)
        print("\n".join(f"  {uri:52s} {what}" for uri, what in sources))
    return 0


def _cameras(heading: str, lister: Callable[[], list[tuple[str, str]]]) -> None:
    """One section of cameras: each URI and what it is, or why none could be listed."""
    print(heading)
    try:
        found = lister()
    except StationError as error:
        print(f"  none listed: {error}")
        return
    print("\n".join(f"  {uri:28s} {what}" for uri, what in found) if found else "  none found")
