"""The web wall under load: many MJPEG viewers and stats pollers against a wall fed at 30 fps.

    station bench web [--repeats 1] [--clients 50] [--slow 5] [--pollers 10] [--seconds 10]
                      [--against REV]
    station bench web --loop [--repeats 1] [--clients 200] [--abusive 150] [--seconds 10]

Each server is measured in a process of its own: it opens an ``http://127.0.0.1:0`` wall,
feeds it 512² frames (about 40 kB of JPEG each) at 30 fps from a thread, as the loop's wall
thread would, and starts a load process of asyncio sockets: ``--clients`` MJPEG viewers, of
which ``--slow`` read through a 16 kB receive buffer at about 80 kB/s (a phone on a poor
link), and ``--pollers`` that fetch ``/stats.json`` every 0.3 s as the page does.

Reported per server (the median over repeats): frames delivered per second to the median
and the slowest of the fast viewers and to the median slow viewer, the stats polls' p50 and
p99 response time, the loop-side cost of ``show()`` (median and p99 µs), the server
process's CPU (% of one core, feeding and JPEG encoding included) and the most resident
memory and threads it had under load. ``--against REV`` measures ``station/walls/http.py`` as it was at a
git revision too, in the same run (a checkout only).

``--loop`` measures what viewers cost the live loop instead: :mod:`station.bench.web_loop`.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import json
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from station.bench.common import arguments, parse, print_table
from station.bench.web_loop import MARKER, fast_viewer, measure_loop
from station.core.checkout import CHECKOUT
from station.core.console import progress
from station.core.errors import StationError
from station.walls import WallFrame
from station.walls.http import HttpWall

FPS = 30.0
SIZE = 512
COLUMNS = (
    ("viewer fps", "viewer_fps", "{:.1f}"),
    ("slowest", "slowest_fps", "{:.1f}"),
    ("slow fps", "slow_fps", "{:.1f}"),
    ("stats p50 ms", "stats_p50_ms", "{:.1f}"),
    ("p99 ms", "stats_p99_ms", "{:.1f}"),
    ("show µs", "show_us", "{:.1f}"),
    ("p99 µs", "show_p99_us", "{:.1f}"),
    ("CPU %", "cpu_percent", "{:.0f}"),
    ("peak RSS MiB", "rss_mib", "{:.0f}"),
    ("threads", "threads", "{:d}"),
)
"""The table's columns after the server's: heading, key of a server's figures, cell format."""


def _frames(count: int = 30) -> list[np.ndarray]:
    """Smooth moving pictures with some grain, so each JPEG is about the size of a relit frame's."""
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    grain = np.random.default_rng(0).normal(0, 6, (SIZE, SIZE, 3))
    frames = []
    for i in range(count):
        phase = 2 * np.pi * i / count
        base = 128 + 90 * np.stack([np.sin(6 * x + phase), np.cos(5 * y - phase), np.sin(4 * (x + y))], -1)
        frames.append(np.clip(base + grain, 0, 255).astype(np.uint8))
    return frames


def _http_wall_at(revision: str):
    """The ``HttpWall`` class of ``station/walls/http.py`` as it was at ``revision``."""
    try:
        source = subprocess.run(
            ["git", "-C", str(CHECKOUT), "show", f"{revision}:station/walls/http.py"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        raise StationError(f"git has no station/walls/http.py at {revision!r} in {CHECKOUT}") from None
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "http_at_revision.py"
        path.write_text(source, encoding="utf-8")
        spec = importlib.util.spec_from_file_location("station.walls.http_at_revision", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    return module.HttpWall


def _feed(
    wall, frames: list[np.ndarray], stop: threading.Event, shown_us: list[float], samples: list[tuple]
) -> None:
    """Show frames at :data:`FPS` until ``stop``, timing each ``show()`` (the loop's cost), and
    once a second a stats record to the wall and a sample of :func:`_process_figures`."""
    next_s, index = time.perf_counter(), 0
    while not stop.is_set():
        rgb = frames[index % len(frames)]
        frame = WallFrame(index, rgb, rgb, np.ones(rgb.shape[:2], bool), index, time.perf_counter())
        start = time.perf_counter_ns()
        wall.show(frame)
        shown_us.append((time.perf_counter_ns() - start) / 1e3)
        if index % int(FPS) == 0:
            wall.stats({"time": time.time(), "fps": FPS, "frames": index})
            samples.append(_process_figures())
        index += 1
        next_s += 1 / FPS
        time.sleep(max(0.0, next_s - time.perf_counter()))


def _process_figures() -> tuple[float, float, int]:
    """CPU seconds so far, resident MiB now, and threads."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    rss_kib = next(
        int(line.split()[1])
        for line in Path("/proc/self/status").read_text().splitlines()
        if line[:6] == "VmRSS:"
    )
    return usage.ru_utime + usage.ru_stime, rss_kib / 1024, threading.active_count()


def serve_one(kind: str, options: argparse.Namespace) -> dict:
    """One server under load, in this process: the figures of one row."""
    wall = (HttpWall if kind == "now" else _http_wall_at(kind))("127.0.0.1:0")
    stop, shown_us, samples = threading.Event(), list[float](), list[tuple[float, float, int]]()
    feeder = threading.Thread(target=_feed, args=(wall, _frames(), stop, shown_us, samples), daemon=True)
    feeder.start()
    time.sleep(1.0)  # warm: the first encodes, the first stats
    cpu0, wall0, first = _process_figures()[0], time.perf_counter(), len(samples)
    load = subprocess.run(
        [sys.executable, "-m", __spec__.name, "--load", wall.url, *_load_flags(options)],
        stdout=subprocess.PIPE,
        text=True,
        check=True,
    )
    cpu1, elapsed = _process_figures()[0], time.perf_counter() - wall0
    stop.set()
    feeder.join(5)
    wall.close()
    clients = json.loads(load.stdout)
    p50_us, p99_us = np.percentile(shown_us, [50, 99])
    return {
        **clients,
        "show_us": float(p50_us),
        "show_p99_us": float(p99_us),
        "cpu_percent": 100 * (cpu1 - cpu0) / elapsed,
        "rss_mib": max(sample[1] for sample in samples[first:]),
        "threads": max(sample[2] for sample in samples[first:]),
    }


def _load_flags(options: argparse.Namespace) -> list[str]:
    return [f"--{name}={getattr(options, name)}" for name in ("clients", "slow", "pollers", "seconds")]


async def _viewer(host: str, port: int, seconds: float, slow: bool) -> float:
    """Frames per second one MJPEG viewer receives; a slow one reads 4 kB every 50 ms."""
    if not slow:
        return await fast_viewer(host, port, seconds)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16384)
    sock.setblocking(False)
    await asyncio.get_running_loop().sock_connect(sock, (host, port))
    reader, writer = await asyncio.open_connection(sock=sock)
    writer.write(f"GET /stream.mjpg HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode())
    count, tail, end = 0, b"", time.perf_counter() + seconds
    try:
        while (left := end - time.perf_counter()) > 0:
            chunk = await asyncio.wait_for(reader.read(4096), left)
            if not chunk:
                break
            data = tail + chunk
            count += data.count(MARKER)
            tail = data[-(len(MARKER) - 1) :]
            await asyncio.sleep(0.05)
    except TimeoutError:
        pass
    writer.close()
    return count / seconds


async def _poller(host: str, port: int, seconds: float) -> list[float]:
    """Response times (ms) of ``/stats.json`` fetched every 0.3 s, each on a new connection."""
    times, end = [], time.perf_counter() + seconds
    while time.perf_counter() < end:
        start = time.perf_counter()
        reader, writer = await asyncio.open_connection(host, port)
        writer.write(f"GET /stats.json HTTP/1.1\r\nHost: {host}:{port}\r\nConnection: close\r\n\r\n".encode())
        await reader.read()  # to the end: the server closes
        writer.close()
        times.append((time.perf_counter() - start) * 1e3)
        await asyncio.sleep(max(0.0, 0.3 - (time.perf_counter() - start)))
    return times


async def _load(url: str, options: argparse.Namespace) -> dict:
    host, port = url.removeprefix("http://").rstrip("/").rsplit(":", 1)
    fast = options.clients - options.slow
    viewers = [_viewer(host, int(port), options.seconds, slow=i >= fast) for i in range(options.clients)]
    pollers = [_poller(host, int(port), options.seconds) for _ in range(options.pollers)]
    fps, poll_times = await asyncio.gather(asyncio.gather(*viewers), asyncio.gather(*pollers))
    polls = [t for times in poll_times for t in times]
    p50, p99 = np.percentile(polls, [50, 99]) if polls else (float("nan"),) * 2
    return {
        "viewer_fps": statistics.median(fps[:fast]) if fast else float("nan"),
        "slowest_fps": min(fps[:fast]) if fast else float("nan"),
        "slow_fps": statistics.median(fps[fast:]) if options.slow else float("nan"),
        "stats_p50_ms": float(p50),
        "stats_p99_ms": float(p99),
    }


def _table(title: str, rows: list[tuple[str, dict]]) -> None:
    cells = [[server, *(fmt.format(figures[key]) for _, key, fmt in COLUMNS)] for server, figures in rows]
    print_table(title, ("server", *(heading for heading, _, _ in COLUMNS)), cells)


def _median_figures(runs: list[dict]) -> dict:
    return {key: type(runs[0][key])(statistics.median(run[key] for run in runs)) for key in runs[0]}


def main() -> None:
    parser = arguments(__doc__ or "", repeats=1)
    parser.add_argument("--clients", type=int, help="MJPEG viewers (default 50; with --loop, 200)")
    parser.add_argument("--slow", type=int, default=5, help="of which slow ones")
    parser.add_argument("--pollers", type=int, default=10, help="stats pollers")
    parser.add_argument("--seconds", type=float, default=10.0, help="the load's length")
    parser.add_argument("--against", metavar="REV", help="also measure station/walls/http.py at REV")
    parser.add_argument("--loop", action="store_true", help="the live loop's fps under viewers instead")
    parser.add_argument("--abusive", type=int, default=150, help="with --loop: misbehaving viewers")
    parser.add_argument("--load", metavar="URL", help=argparse.SUPPRESS)  # the load process
    parser.add_argument("--serve", metavar="KIND", help=argparse.SUPPRESS)  # one server's process
    options = parse(parser)
    options.clients = options.clients or (200 if options.loop else 50)
    if options.loop and not 0 <= options.abusive < options.clients:
        parser.error("--abusive must be fewer than --clients, so that some viewers read")
    if options.load:
        print(json.dumps(asyncio.run(_load(options.load, options))))
    elif options.serve:
        print(json.dumps(serve_one(options.serve, options)))
    elif options.loop:
        measure_loop(options)
    else:
        if options.against:
            try:
                _http_wall_at(options.against)
            except StationError as error:
                parser.error(str(error))
        measure(options)


def measure(options: argparse.Namespace) -> None:
    """Each server (the one at ``--against``, then this checkout's) in processes of its own,
    ``--repeats`` times, and the table of their medians."""
    kinds = ([options.against] if options.against else []) + ["now"]
    rows = []
    with progress(len(kinds) * options.repeats, "web") as bar:
        for kind in kinds:
            bar.advance(0, f"the wall {'of this checkout' if kind == 'now' else f'at {kind}'}")
            runs = []
            for _ in range(options.repeats):
                command = [sys.executable, "-m", __spec__.name, f"--serve={kind}", *_load_flags(options)]
                done = subprocess.run(command, capture_output=True, text=True, check=True)
                runs.append(json.loads(done.stdout))
                bar.step()
            rows.append((kind, _median_figures(runs)))
    _table(
        f"{options.clients} MJPEG viewers ({options.slow} slow) and {options.pollers} stats pollers for "
        f"{options.seconds:g} s against a wall fed {SIZE}² frames at {FPS:g} fps; "
        f"medians of {options.repeats}",
        rows,
    )


if __name__ == "__main__":
    main()
