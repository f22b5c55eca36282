"""Site A as a child process on this machine, for ``station demo --two-sites`` and the benchmark.

:func:`site_a_process` makes throwaway keys, starts ``station publish`` on a loopback port the
system picks, waits for the address it prints, and stops it (SIGTERM: it closes cleanly) when
the block ends. Its logs go to this process's stderr as it writes them; its stdout (the
summary) too, each line marked ``site A |``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from station.core.errors import StationError
from station.loop.sites.keys import make_keys

__all__ = ["SiteA", "site_a_process"]

START_TIMEOUT_S = 60.0
"""How long Site A may take to start (imports, the camera, the tables) before it is given up."""


@dataclass(frozen=True)
class SiteA:
    """A running Site A: its address, and the key folder its Site B takes."""

    address: str
    site_b_keys: Path
    process: subprocess.Popen


@contextmanager
def site_a_process(camera: str, options: Sequence[str] = ()) -> Iterator[SiteA]:
    """``station publish --camera camera`` with ``options``, on loopback with new keys."""
    with tempfile.TemporaryDirectory(prefix="station-keys-") as folder:
        keys = make_keys(Path(folder) / "keys")
        command = [
            sys.executable,
            "-m",
            "station",
            "publish",
            "--camera",
            camera,
            "--bind",
            "tcp://127.0.0.1:0",
            "--keys",
            str(keys / "site-a"),
            *options,
        ]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        try:
            address = _address(process)
            yield SiteA(address, keys / "site-b", process)
        finally:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def _address(process: subprocess.Popen) -> str:
    """The address Site A prints once it listens (``publishing on tcp://…``); the rest of what
    it prints goes on to this process's stderr."""
    found: list[str] = []
    listening = threading.Event()

    def read() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            if line.startswith("publishing on ") and not found:
                found.append(line.split()[-1])
                listening.set()
            else:
                sys.stderr.write(f"site A | {line}")

    threading.Thread(target=read, name="site A output", daemon=True).start()
    deadline = time.monotonic() + START_TIMEOUT_S
    while not listening.wait(0.1):
        code = process.poll()
        if code is not None:
            raise StationError(f"Site A (station publish) did not start: it exited with code {code}")
        if time.monotonic() > deadline:
            raise StationError(f"Site A (station publish) did not listen in {START_TIMEOUT_S:.0f} s")
    return found[0]
