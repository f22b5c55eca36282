"""The command lines of the benchmark's processes: Site A (``station publish``), Site B
(``station run``), both sites' config, and this package's own child roles (``--child ROLE``,
:mod:`station.bench.sites.roles`), a subscriber the commonest of them."""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from station.bench.sites.plan import LIGHTING_INTERVAL_S, MODULE, URI
from station.bench.sites.processes import Child, Processes

__all__ = [
    "opencl_of",
    "role_argv",
    "site_b_argv",
    "start_site_a",
    "start_subscriber",
    "station_argv",
    "write_config",
]


def station_argv(*args: str) -> list[str]:
    """``station ARGS`` in this Python."""
    return [sys.executable, "-m", "station", *args]


def role_argv(role: str, **options: Any) -> list[str]:
    """This package as one of its own child processes (:data:`~station.bench.sites.roles.ROLES`)."""
    return [sys.executable, "-m", MODULE, "--child", role, "--child-options", json.dumps(options)]


def start_site_a(
    procs: Processes,
    name: str,
    keys: Path,
    config: Path,
    *,
    bind: str = "tcp://127.0.0.1:0",
    summary: Path | None = None,
) -> tuple[Child, str]:
    """``station publish`` of the fixture; the process and the address it listens on."""
    argv = station_argv(
        "publish", "--config", str(config), "--camera", URI, "--bind", bind, "--keys", str(keys)
    )
    if summary is not None:
        argv += ["--summary", str(summary)]
    child = procs.start(name, argv)
    return child, child.wait_line("publishing on ").split()[-1]


def site_b_argv(
    config: Path, lighting: Sequence[str], seconds: float, summary: Path, telemetry: Path | None = None
) -> list[str]:
    """``station run`` of the fixture's subject into ``null:``, lit by ``lighting`` (its options)."""
    argv = station_argv("run", "--config", str(config), *lighting, "--subject", URI, "--wall", "null:")
    argv += ["--seconds", f"{seconds:g}", "--summary", str(summary)]
    return argv + (["--telemetry", str(telemetry)] if telemetry is not None else [])


def write_config(
    path: Path, *, heartbeat_s: float | None = None, heartbeat_timeout_s: float | None = None
) -> Path:
    """Both sites' config: a new lighting from every bracket, one every 0.3 s at most."""
    text = f"[run]\nlighting_interval_s = {LIGHTING_INTERVAL_S}\n\n[lights]\nreuse_threshold = 0.0\n"
    if heartbeat_s is not None and heartbeat_timeout_s is not None:
        text += f"\n[sites]\nheartbeat_s = {heartbeat_s}\nheartbeat_timeout_s = {heartbeat_timeout_s}\n"
    path.write_text(text)
    return path


def opencl_of(child: Child) -> str:
    """The OpenCL device a station process logged that it chose."""
    found = re.search(r"OpenCL: (.*)", child.stderr())
    return found[1].strip() if found else "not logged"


def start_subscriber(
    procs: Processes,
    name: str,
    endpoint: str,
    config: Path,
    keys: Path | None,
    mode: str,
    ack: str | None = None,
) -> Child:
    """The ``subscriber`` role (:mod:`station.bench.sites.subscriber_role`) on ``endpoint``, in
    ``mode`` (``decode``, ``header`` or ``worker``), acknowledging to ``ack`` when given."""
    return procs.start(
        name,
        role_argv(
            "subscriber",
            endpoint=endpoint,
            config=str(config),
            keys=None if keys is None else str(keys),
            mode=mode,
            ack=ack,
        ),
    )
