"""What the benchmark scripts share: their command line, and measuring on every OpenCL device.

Each benchmark is a module run as ``python -m station.bench.MODULE`` (``station bench NAME``
starts it so), in a process of its own, since a process keeps the OpenCL device it first chose.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

from station.kernels.device import ENV_VAR, list_devices

__all__ = ["arguments", "on_every_device"]


def arguments(doc: str, repeats: int, *, per_device: bool = False) -> argparse.ArgumentParser:
    """The script's parser: its docstring's first line, ``--repeats`` (default ``repeats``) and,
    for a script measured on every device, ``--here`` (this process's device only)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=repeats)
    if per_device:
        parser.add_argument(
            "--here", action="store_true", help="measure only the device this process selects"
        )
    return parser


def on_every_device(module: str, argv: list[str]) -> None:
    """Run ``python -m MODULE --here ARGV`` once per OpenCL device, each in a process of its own
    with STATION_CL_DEVICE naming the device (a process keeps the device it first chose)."""
    for info in list_devices():
        env = {**os.environ, ENV_VAR: info.device}
        subprocess.run([sys.executable, "-m", module, "--here", *argv], env=env, check=False)
