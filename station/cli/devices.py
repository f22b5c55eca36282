"""``station devices``: the OpenCL devices (the one used starred), cameras and fake sources."""

from __future__ import annotations

import argparse
import os

from station.core.errors import StationError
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
