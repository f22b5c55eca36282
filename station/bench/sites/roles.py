"""The benchmark's own processes: ``python -m station.bench.sites --child ROLE --child-options
JSON`` runs one of :data:`ROLES` (:func:`~station.bench.sites.launch.role_argv` builds that
command line) until it ends or SIGTERM."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any

from station.bench.sites.publisher_role import publisher_role
from station.bench.sites.subscriber_role import subscriber_role
from station.bench.sites.updates_role import updates_role

__all__ = ["ROLES", "run_child"]

ROLES: dict[str, Callable[[dict[str, Any], threading.Event], None]] = {
    "subscriber": subscriber_role,
    "publisher": publisher_role,
    "updates": updates_role,
}
"""The benchmark's own processes (``--child ROLE --child-options JSON``)."""


def run_child(role: str, options: dict[str, Any]) -> None:
    """Run one role until it ends or SIGTERM: subscribers stop their loop on it; the others
    leave at once (their ``finally`` closes the sockets)."""
    stop = threading.Event()

    def terminate(signum: int, frame: object) -> None:
        stop.set()
        if role != "subscriber":
            raise SystemExit(0)

    signal.signal(signal.SIGTERM, terminate)
    ROLES[role](options, stop)
