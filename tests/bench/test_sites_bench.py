"""``station bench sites``'s own pieces, not the benchmark: the bytes-per-update table of a small
lighting (every payload and maps dtype, Site B's completion only where the message lacks maps),
the stall proxy forwarding both ways, holding while held and sending what it held on release, and
the package run as ``python -m station.bench.sites`` (how ``station bench sites`` and the
benchmark's own ``--child`` processes start it)."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading

import pytest

from station.bench.sites import HoldingProxy, Plan, bytes_per_update, bytes_rows
from station.bench.sites.plan import MODULE
from station.bench.sites.roles import ROLES
from station.cli.tools import BENCHMARKS
from station.core.lighting_message import PAYLOADS
from station.loop.settings import Settings
from tests.loop.sites.peer import good_lighting


def test_the_bytes_table_has_a_row_per_payload_and_dtype():
    rows = bytes_per_update(good_lighting(height=8), Settings(), repeats=1)
    assert [(row["payload"], row["maps_dtype"]) for row in rows] == [
        (payload, dtype) for payload in PAYLOADS for dtype in ("float16", "float32")
    ]
    by = {(row["payload"], row["maps_dtype"]): row for row in rows}
    assert by["maps", "float16"]["maps"] == ["env_radiance", "irradiance", "specular"]
    assert by["env", "float16"]["maps"] == ["env_radiance"]
    assert by["env", "float16"]["bytes"] < by["maps", "float16"]["bytes"] < by["maps", "float32"]["bytes"]
    assert by["maps", "float16"]["complete_ms"] is None  # Site B has every map it shades with
    assert by["env", "float16"]["complete_ms"] is not None
    cells = bytes_rows(rows)
    assert len(cells) == 4 and all(len(row) == 9 for row in cells)
    assert cells[0][:5] == ["maps", "float16", "env, irradiance, specular", cells[0][3], "100%"]
    assert cells[0][7] == "" and cells[2][7] != ""


def _echo_server() -> tuple[socket.socket, int]:
    """A loopback server that sends back whatever each connection sends it."""
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                connection, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=_echo, args=(connection,), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


def _echo(connection: socket.socket) -> None:
    with connection:
        while data := connection.recv(4096):
            connection.sendall(data)


def _read(sock: socket.socket, size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = sock.recv(size - len(data))
        if not chunk:
            break
        data += chunk
    return data


def test_the_proxy_forwards_holds_and_releases_in_order():
    server, port = _echo_server()
    try:
        with (
            HoldingProxy(("127.0.0.1", port)) as proxy,
            socket.create_connection(("127.0.0.1", proxy.port)) as sock,
        ):
            sock.settimeout(2.0)
            sock.sendall(b"hello")
            assert _read(sock, 5) == b"hello"
            proxy.hold()
            sock.sendall(b"held ")
            sock.sendall(b"twice")
            sock.settimeout(0.3)
            with pytest.raises(TimeoutError):
                sock.recv(16)  # nothing passes while held, and the connection stays open
            sock.settimeout(2.0)
            proxy.release()
            assert _read(sock, 10) == b"held twice"
            sock.sendall(b"after")
            assert _read(sock, 5) == b"after"
            assert proxy.connections == 1 and proxy.events == []
    finally:
        server.close()


def test_a_side_that_closes_is_recorded_with_what_was_held_for_it():
    server, port = _echo_server()
    try:
        with HoldingProxy(("127.0.0.1", port)) as proxy:
            sock = socket.create_connection(("127.0.0.1", proxy.port))
            sock.sendall(b"x")
            sock.settimeout(2.0)
            assert _read(sock, 1) == b"x"
            proxy.hold()
            sock.sendall(b"lost")
            sock.close()
            for _ in range(100):
                if proxy.events:
                    break
                threading.Event().wait(0.02)
            (event,) = proxy.events
            assert event["closed_by"] == "client" and event["dropped"] == 4
    finally:
        server.close()


def test_quick_is_shorter_than_full():
    quick, full = Plan.quick(None, None), Plan.full(None, None)
    assert quick.repeats < full.repeats and quick.seconds < full.seconds
    assert Plan.full(5, 2.0).repeats == 5 and Plan.full(5, 2.0).seconds == 2.0


def test_the_package_runs_as_a_module_with_its_child_roles():
    assert f"station.bench.{BENCHMARKS['sites']}" == MODULE == "station.bench.sites"
    run = subprocess.run(
        [sys.executable, "-m", MODULE, "--help"], capture_output=True, text=True, check=False, timeout=60
    )
    assert run.returncode == 0 and "Two sites on loopback" in run.stdout
    assert "--child" not in run.stdout  # hidden: the benchmark's own processes
    assert set(ROLES) == {"subscriber", "publisher", "updates"}
