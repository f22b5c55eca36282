"""What web viewers cost the live loop (issue 16): ``station bench web --loop``.

    station bench web --loop [--repeats 1] [--clients 200] [--abusive 150] [--seconds 10]

``station run`` replays the bundled fixture for ``--seconds`` into ``http://127.0.0.1:0`` while
one MJPEG viewer, then ``--clients`` viewers, then ``--clients`` of which ``--abusive``
misbehave (half ask for the stream and never read it, half send a request head that never ends,
a line a second, and come back when the wall drops them) watch it; the three runs take turns
``--repeats`` times. Reported per case: the loop's warm fps (its run summary; the median over
repeats and each run's), that against one viewer's, and the frames per second the median
reading viewer got.

The viewers run in the benchmark's process, each an asyncio protocol that only counts the
parts arriving, so that they stand in for viewers on other machines and take as little of
this machine's CPU from the station as they can.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from station.bench.common import print_table
from station.core.checkout import DEMO_FIXTURE
from station.core.console import progress
from station.core.errors import StationError

__all__ = ["MARKER", "fast_viewer", "loop_fps", "measure_loop"]

MARKER = b"--station-frame"
"""What starts each part of the wall's MJPEG stream."""


class _PartCounter(asyncio.Protocol):
    """Counts the MJPEG parts arriving, as cheaply as a reader can: it stands in for a viewer on
    another machine, whose reading costs the station nothing."""

    def __init__(self) -> None:
        self.count, self._tail = 0, b""
        self.closed = asyncio.get_running_loop().create_future()

    def data_received(self, data: bytes) -> None:
        self.count += data.count(MARKER) + (self._tail + data[: len(MARKER) - 1]).count(MARKER)
        self._tail = data[1 - len(MARKER) :]

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.closed.done():
            self.closed.set_result(None)


async def fast_viewer(host: str, port: int, seconds: float) -> float:
    """Frames per second one MJPEG viewer receives, read as fast as they come."""
    transport, counter = await asyncio.get_running_loop().create_connection(_PartCounter, host, port)
    transport.write(f"GET /stream.mjpg HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode())
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(asyncio.shield(counter.closed), seconds)
    transport.close()
    return counter.count / seconds


LOOP_RUN = (
    "run",
    "--camera",
    f"replay://{DEMO_FIXTURE}?loop=1",
    "--subject",
    f"replay://{DEMO_FIXTURE}?loop=1",
)
"""``station run`` of the bundled fixture, as issue 16 measures it."""


async def _non_reader(host: str, port: int, end: float) -> None:
    """Asks for the stream through a 4 kB receive buffer and never reads a byte of it."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.setblocking(False)
    loop = asyncio.get_running_loop()
    await loop.sock_connect(sock, (host, port))
    await loop.sock_sendall(sock, f"GET /stream.mjpg HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode())
    await asyncio.sleep(max(0.0, end - time.perf_counter()))
    sock.close()


async def _slowloris(host: str, port: int, end: float) -> None:
    """Sends a request head that never ends, a line a second, again when dropped."""
    while time.perf_counter() < end:
        reader, writer = await asyncio.open_connection(host, port)
        writer.write(f"GET /stream.mjpg HTTP/1.1\r\nHost: {host}:{port}\r\n".encode())
        with contextlib.suppress(ConnectionError):
            while time.perf_counter() < end and not reader.at_eof():
                writer.write(b"X-Slow: 1\r\n")
                await writer.drain()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(reader.read(1), 1.0)
        writer.close()


async def _loop_load(url: str, readers: int, abusive: int, seconds: float) -> list[float]:
    """``readers`` viewers, the last ``abusive`` of them misbehaving, for ``seconds``: the
    frames per second of each reading one."""
    host, port_text = url.removeprefix("http://").rstrip("/").rsplit(":", 1)
    port, end = int(port_text), time.perf_counter() + seconds
    reading = [fast_viewer(host, port, seconds) for _ in range(readers - abusive)]
    holding = [_non_reader(host, port, end) for _ in range(abusive // 2)]
    holding += [_slowloris(host, port, end) for _ in range(abusive - abusive // 2)]
    fps, _ = await asyncio.gather(asyncio.gather(*reading), asyncio.gather(*holding))
    return fps


def loop_fps(readers: int, abusive: int, seconds: float) -> tuple[float, float]:
    """The loop's warm fps (its run summary) with these viewers, and the median reading viewer's."""
    with tempfile.TemporaryDirectory() as folder:
        summary = Path(folder) / "summary.json"
        command = [sys.executable, "-m", "station", *LOOP_RUN, "--wall", "http://127.0.0.1:0"]
        command += ["--seconds", f"{seconds:g}", "--summary", str(summary), "-qq"]
        with subprocess.Popen(command, stdout=subprocess.PIPE, text=True) as run:
            assert run.stdout is not None
            url = run.stdout.readline().strip()  # printed once the wall listens, before start-up
            fps = asyncio.run(_loop_load(url, readers, abusive, seconds))
            if run.wait() != 0:
                raise StationError(f"station run under {readers} viewers exited {run.returncode}")
        return json.loads(summary.read_text())["fps"], statistics.median(fps)


def measure_loop(options: argparse.Namespace) -> None:
    """The three cases of ``--loop``, taking turns ``--repeats`` times, and their table."""
    cases = [
        ("1 viewer", 1, 0),
        (f"{options.clients} viewers", options.clients, 0),
        (f"{options.clients} viewers, {options.abusive} abusive", options.clients, options.abusive),
    ]
    runs: dict[str, list[tuple[float, float]]] = {name: [] for name, _, _ in cases}
    with progress(len(cases) * options.repeats, "web --loop") as bar:
        for _ in range(options.repeats):
            for name, readers, abusive in cases:
                bar.advance(0, name)
                runs[name].append(loop_fps(readers, abusive, options.seconds))
                bar.step()
    alone = statistics.median(fps for fps, _ in runs[cases[0][0]])
    cells = []
    for name, figures in runs.items():
        fps = statistics.median(f for f, _ in figures)
        each = " ".join(f"{f:.1f}" for f, _ in figures)
        viewer = statistics.median(v for _, v in figures)
        cells.append([name, f"{fps:.1f}", f"{100 * (fps / alone - 1):+.0f}%", each, f"{viewer:.1f}"])
    print_table(
        f"station run of the bundled fixture into a web wall for {options.seconds:g} s; medians of "
        f"{options.repeats}, the cases taking turns",
        ("viewers", "loop fps", "vs 1 viewer", "each run", "viewer fps"),
        cells,
    )
