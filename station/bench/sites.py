"""Two sites on loopback (issue 17): what splitting the loop at the lighting costs, and Site B under faults.

``station bench sites`` prints seven tables.

    station bench sites [--repeats 3] [--quick] [--seconds 10]

Every site is a process of its own on this machine: Site A is ``station publish`` and Site B
``station run --lighting tcp://127.0.0.1:PORT`` into ``null:``, with CURVE keys from
:func:`~station.loop.sites.keys.make_keys`, both replaying the bundled fixture. They share this
machine's cores, so a remote run here costs both halves' work on one machine plus the transport.
Site A lights every bracket afresh (``[lights] reuse_threshold = 0``, a bracket every 0.3 s), so
each bracket is a new lighting message, never a confirm. The tables:

1. lighting latency: Site A's capture to the first Site B frame shaded with that lighting done
   (Site B's summary, ``lighting_latency_ms``; one clock, ``time.time()``), split into Site A's
   part (its merge, unwrap, lights and specular medians) and the rest (encode, transport, the
   wait for Site B's next frame and that frame); with the one-process loop beside it;
2. bytes per update for each payload (``maps``, ``env``) and maps dtype, from
   :func:`~station.core.lighting_message.encode_lighting` on the fixture's real lighting, with
   the encode and decode times and Site B's extra work for ``env``
   (:class:`~station.loop.sites.remote_worker.LightingCompletion`);
3. the update rate one core of Site A sustains: a full update (merge → specular, encode, publish
   to one subscriber process that acknowledges it), and publishing a ready lighting alone;
4. Site B's fps and frame latency with remote lighting against local (``--camera``), the same
   subject, wall and seconds, the two taking turns ``--repeats`` times;
5. CURVE against plain TCP: a publisher and a subscriber process pass 500 real lightings one
   at a time; the CPU time per MB at each end (``getrusage`` in each process);
6. fan-out to 1, 4 and 16 subscriber processes at 5 lightings a second: the publisher's CPU and
   the latency p99 from its send to each subscriber's decode done;
7. faults: Site A killed and restarted under a running Site B; a 5 s network stall through a
   proxy that holds what it is sent (:class:`HoldingProxy`); a subscriber and a publisher
   holding the wrong key.

Parts 1 and 4 come from the same runs (10 s each, ``--seconds``). The whole takes about three
minutes here; ``--quick`` (about a minute) shortens every part for a smoke test: 4 s runs, one of
each, 100 messages, 1 and 4 subscribers, a 2.5 s stall with heartbeats of 0.25 s. The
benchmark's own publishers and subscribers (parts 3, 5, 6 and 7) are this module run with a
hidden ``--child ROLE``; every process it starts is stopped when it ends, whatever happened. No
figure here is asserted: the tables report.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import platform
import re
import resource
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import zmq

from station.bench.common import arguments, parse, print_table
from station.core.checkout import DEMO_FIXTURE
from station.core.console import progress
from station.core.errors import StationError
from station.core.lighting_message import (
    PAYLOADS,
    LightingMessage,
    MessageError,
    Origin,
    decode,
    encode_lighting,
    message_bytes,
)
from station.core.products import Lighting
from station.core.timing import StageTimes, median_ms
from station.drivers.sources import open_camera
from station.kernels.runtime import runtime
from station.loop.config import load_config
from station.loop.pipeline import Pipeline
from station.loop.results import RunResult
from station.loop.settings import Settings
from station.loop.sites.keys import PublisherKeys, SubscriberKeys, make_keys
from station.loop.sites.publisher import LightingPublisher
from station.loop.sites.remote_worker import LightingCompletion, RemoteLightingWorker
from station.loop.sites.subscriber import LightingSubscriber
from station.loop.telemetry import Telemetry

__all__ = [
    "HoldingProxy",
    "Plan",
    "bytes_per_update",
    "bytes_rows",
    "fixture_lighting",
    "main",
    "measure",
]

URI = f"replay://{DEMO_FIXTURE}?loop=1"
LIGHTING_INTERVAL_S = 0.3
"""Site A's shortest time between brackets here: each takes ~40 ms of capture and ~40 ms of
lighting, so a new lighting leaves every ~0.4 s."""
START_TIMEOUT_S = 60.0
"""How long a process may take to start (imports, the pipeline, the OpenCL builds)."""
BRACKETS = 4
"""Brackets the Site A core of part 3 cycles through."""
MB = 1e6
MODULE = "station.bench.sites"
"""This module's name, as its child processes run it (``__name__`` is ``__main__`` there)."""


@dataclass(frozen=True)
class Plan:
    """How long and how often each part runs."""

    repeats: int
    seconds: float
    """Each Site B run of parts 1 and 4, past its start-up."""
    messages: int
    """Part 5: lightings passed one at a time per transport."""
    updates: int
    """Part 3: full Site A updates timed (and as many publishes of a ready lighting, twice)."""
    fanout: tuple[int, ...]
    fanout_seconds: float
    fanout_hz: float
    down_s: float
    """Part 7: how long Site A stays killed."""
    stall_s: float
    heartbeat_s: float
    heartbeat_timeout_s: float
    """Part 7's stall: short heartbeats, so the stall shows within the stall."""

    @classmethod
    def full(cls, repeats: int | None, seconds: float | None) -> Plan:
        return cls(repeats or 3, seconds or 10.0, 500, 30, (1, 4, 16), 10.0, 5.0, 3.0, 5.0, 0.5, 2.0)

    @classmethod
    def quick(cls, repeats: int | None, seconds: float | None) -> Plan:
        return cls(repeats or 1, seconds or 4.0, 100, 8, (1, 4), 3.0, 5.0, 1.0, 2.5, 0.25, 1.0)


# --- processes ----------------------------------------------------------------------------------


class Child:
    """One process the benchmark started; its stdout and stderr go to files in ``folder``."""

    def __init__(self, name: str, argv: Sequence[str], folder: Path, *, stdin: bool = False) -> None:
        self.name = name
        self.out, self.err = folder / f"{name}.out", folder / f"{name}.err"
        with self.out.open("w") as out, self.err.open("w") as err:
            self.started_s = time.time()
            self.process = subprocess.Popen(
                list(argv),
                stdout=out,
                stderr=err,
                stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                text=True,
            )

    def lines(self) -> list[str]:
        """The whole lines it has written to stdout so far."""
        text = self.out.read_text(errors="replace")
        return text.splitlines() if text.endswith("\n") else text.splitlines()[:-1]

    def records(self, kind: str) -> list[dict[str, Any]]:
        """The ``KIND {json}`` lines a child role wrote (:class:`_Output`), in order."""
        found = []
        for line in self.lines():
            name, _, body = line.partition(" ")
            if name == kind:
                found.append(json.loads(body))
        return found

    def stderr(self) -> str:
        return self.err.read_text(errors="replace")

    def failed(self, what: str) -> StationError:
        tail = "\n".join(self.stderr().splitlines()[-8:])
        code = self.process.poll()
        state = "is still running" if code is None else f"exited with code {code}"
        return StationError(f"{self.name} {state} {what}; its stderr ends:\n{tail}")

    def wait_line(self, prefix: str, timeout_s: float = START_TIMEOUT_S) -> str:
        """The first stdout line starting with ``prefix``, once it is written."""
        return _wait(
            lambda: next((line for line in self.lines() if line.startswith(prefix)), None),
            timeout_s,
            self,
            f"before it printed {prefix!r}",
        )

    def wait_record(
        self, kind: str, timeout_s: float, where: Callable[[dict[str, Any]], bool] = lambda record: True
    ) -> dict[str, Any]:
        """The first ``kind`` record (:meth:`records`) that ``where`` accepts, once it is written."""
        return _wait(
            lambda: next((r for r in self.records(kind) if where(r)), None),
            timeout_s,
            self,
            f"before it wrote its {kind} record",
        )

    def wait_exit(self, timeout_s: float) -> None:
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise self.failed(f"after {timeout_s:.0f} s") from None
        if code != 0:
            raise self.failed("")

    def send(self, line: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM (each process here ends cleanly on it, writing its summary), then SIGKILL."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.process.stdin is not None:
            with contextlib.suppress(OSError):
                self.process.stdin.close()

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


class Processes:
    """The benchmark's processes: each is stopped when the block ends, whatever happened."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.children: list[Child] = []

    def start(self, name: str, argv: Sequence[str], *, stdin: bool = False) -> Child:
        name = f"{len(self.children):02d}-{name}"
        self.children.append(Child(name, argv, self.folder, stdin=stdin))
        return self.children[-1]

    def __enter__(self) -> Processes:
        return self

    def __exit__(self, *exc: object) -> None:
        running = [child for child in self.children if child.process.poll() is None]
        for child in running:
            child.process.terminate()
        for child in running:
            child.stop(timeout_s=5.0)


def _wait(find: Callable[[], Any], timeout_s: float, child: Child | None, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        found = find()
        if found is not None:
            return found
        if child is not None and child.process.poll() is not None:
            found = find()  # it may have written it just before exiting
            if found is not None:
                return found
            raise child.failed(what)
        if time.monotonic() > deadline:
            if child is not None:
                raise child.failed(f"{what} in {timeout_s:.0f} s")
            raise StationError(f"timed out after {timeout_s:.0f} s {what}")
        time.sleep(0.05)


def _station(*args: str) -> list[str]:
    return [sys.executable, "-m", "station", *args]


def _role(role: str, **options: Any) -> list[str]:
    """This module as one of its own child processes (:data:`ROLES`)."""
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
    argv = _station("publish", "--config", str(config), "--camera", URI, "--bind", bind, "--keys", str(keys))
    if summary is not None:
        argv += ["--summary", str(summary)]
    child = procs.start(name, argv)
    return child, child.wait_line("publishing on ").split()[-1]


def site_b_argv(
    config: Path, lighting: Sequence[str], seconds: float, summary: Path, telemetry: Path | None = None
) -> list[str]:
    """``station run`` of the fixture's subject into ``null:``, lit by ``lighting`` (its options)."""
    argv = _station("run", "--config", str(config), *lighting, "--subject", URI, "--wall", "null:")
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


def _opencl(child: Child) -> str:
    """The OpenCL device a station process logged that it chose."""
    found = re.search(r"OpenCL: (.*)", child.stderr())
    return found[1].strip() if found else "not logged"


def _telemetry(path: Path) -> list[dict[str, Any]]:
    records = []
    if path.is_file():
        for line in path.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                records.append(json.loads(line))
    return records


def _cpu_s() -> float:
    """This process's CPU seconds so far, every thread (the ZeroMQ I/O threads too)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _material(settings: Settings) -> dict[str, Any]:
    """What ``station publish`` tells its Site Bs it culled and prefiltered for."""
    return {
        **asdict(settings.material),
        "diffuse": settings.relight.diffuse,
        "specular": settings.relight.specular,
    }


def _median(values: Sequence[float | None]) -> float:
    numbers = [v for v in values if v is not None]
    return statistics.median(numbers) if numbers else float("nan")


def _note(text: str) -> None:
    print(textwrap.fill(text, 110, initial_indent="  ", subsequent_indent="  "), flush=True)


# --- the fixture's lighting and the bytes per update (part 2) -----------------------------------


def fixture_lighting(settings: Settings) -> Lighting:
    """The bundled fixture's lighting as Site A makes it: its camera's calibration, one bracket."""
    with open_camera(URI) as camera:
        pipeline = Pipeline(camera.factory_calibration(), settings)
        return pipeline.light(camera.capture_bracket(), time.time())


MAP_NAMES = {"env_radiance": "env", "irradiance": "irradiance", "specular": "specular"}
"""The lat-long maps a lighting message may carry, by their array names."""


def bytes_per_update(lighting: Lighting, settings: Settings, repeats: int = 20) -> list[dict[str, Any]]:
    """For each payload and maps dtype: the message's bytes and maps, the encode and decode
    milliseconds (medians of ``repeats``, :func:`~station.core.timing.median_ms`), and the
    milliseconds Site B then spends completing it (None where the message holds every map)."""
    origin = Origin("bench", "bench", 1, time.time())
    completion = LightingCompletion(settings)
    rows = []
    for payload in PAYLOADS:
        for dtype in ("float16", "float32"):
            encode = partial(
                encode_lighting,
                lighting,
                origin,
                material=_material(settings),
                payload=payload,
                maps_dtype=dtype,
            )
            frames = encode()
            received = [f if isinstance(f, bytes) else f.tobytes() for f in frames]  # as a socket delivers
            message = decode(received)
            if not isinstance(message, LightingMessage):
                raise StationError("the fixture's lighting was encoded as something else than a lighting")
            header = json.loads(received[0])
            complete_ms = None
            if completion.missing(message.lighting):
                complete_ms = median_ms(partial(completion, message.lighting), repeats)
            rows.append(
                {
                    "payload": payload,
                    "maps_dtype": dtype,
                    "bytes": message_bytes(frames),
                    "maps": [a["name"] for a in header["arrays"] if a["name"] in MAP_NAMES],
                    "encode_ms": median_ms(encode, repeats),
                    "decode_ms": median_ms(partial(decode, received), repeats),
                    "complete_ms": complete_ms,
                }
            )
    return rows


def bytes_rows(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """:func:`bytes_per_update` as the cells of its table (blank: nothing to do)."""
    base = rows[0]["bytes"]
    cells = []
    for row in rows:
        maps = ", ".join(MAP_NAMES[name] for name in row["maps"])
        complete = row["complete_ms"]
        site_b = row["decode_ms"] + (complete or 0.0)
        cells.append(
            [
                row["payload"],
                row["maps_dtype"],
                maps,
                f"{row['bytes'] / 1e3:.1f}",
                f"{100 * row['bytes'] / base:.0f}%",
                f"{row['encode_ms']:.2f}",
                f"{row['decode_ms']:.2f}",
                "" if complete is None else f"{complete:.2f}",
                f"{site_b:.2f}",
            ]
        )
    return cells


# --- the proxy of the stall ----------------------------------------------------------------------


class _Pipe:
    """One direction of a proxied connection: forwards, or buffers while held."""

    def __init__(self, source: socket.socket, target: socket.socket, held: bool) -> None:
        self.source, self.target = source, target
        self.lock = threading.Lock()
        self.held = held
        self.buffer: list[bytes] = []
        self.forwarded = 0
        self.buffered = 0

    def pump(self) -> str:
        """Forward until either side closes; what ended it."""
        try:
            while True:
                data = self.source.recv(1 << 16)
                if not data:
                    return "closed"
                with self.lock:
                    if self.held:
                        self.buffer.append(data)
                        self.buffered += len(data)
                    else:
                        self.target.sendall(data)
                        self.forwarded += len(data)
        except OSError:
            return "error"

    def hold(self) -> None:
        with self.lock:
            self.held = True

    def release(self) -> None:
        with self.lock:
            self.held = False
            data, self.buffer = b"".join(self.buffer), []
            self.buffered = 0
            if data:
                with contextlib.suppress(OSError):
                    self.target.sendall(data)
                    self.forwarded += len(data)


class HoldingProxy:
    """A TCP proxy on loopback to ``upstream`` (host, port) that can stall like a network.

    It forwards both ways until :meth:`hold`; then it forwards nothing but goes on reading both
    sides, so the connections stay open and what either peer sends is buffered, as a stalled
    network's queues would hold it; :meth:`release` sends what it holds, in order, and
    forwarding goes on. A connection accepted while held is held too. When either side closes,
    the proxy closes the other, and what it held for them is dropped: :attr:`events` says who
    closed each connection, when, and how much it dropped.
    """

    def __init__(self, upstream: tuple[str, int], host: str = "127.0.0.1") -> None:
        self.upstream = upstream
        self._server = socket.create_server((host, 0))
        self._server.settimeout(0.1)
        self.port = self._server.getsockname()[1]
        self.address = f"tcp://{host}:{self.port}"
        self.events: list[dict[str, Any]] = []
        self.connections = 0
        self._lock = threading.Lock()
        self._held = False
        self._pipes: list[_Pipe] = []
        self._sockets: list[socket.socket] = []
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="proxy", daemon=True)
        self._thread.start()

    def hold(self) -> None:
        with self._lock:
            self._held = True
            pipes = list(self._pipes)
        for pipe in pipes:
            pipe.hold()

    def release(self) -> None:
        with self._lock:
            self._held = False
            pipes = list(self._pipes)
        for pipe in pipes:
            pipe.release()

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=2)
        self._server.close()
        with self._lock:
            sockets = list(self._sockets)
        for sock in sockets:
            _shut(sock)

    def __enter__(self) -> HoldingProxy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            client.settimeout(None)
            try:
                upstream = socket.create_connection(self.upstream, timeout=5)
            except OSError:
                client.close()
                continue
            upstream.settimeout(None)
            with self._lock:
                self.connections += 1
                number = self.connections
                up = _Pipe(client, upstream, self._held)
                down = _Pipe(upstream, client, self._held)
                self._pipes += [up, down]
                self._sockets += [client, upstream]
            ended = threading.Event()
            for pipe, side in ((up, "client"), (down, "upstream")):
                threading.Thread(
                    target=self._run, args=(pipe, (up, down), side, number, ended), daemon=True
                ).start()

    def _run(
        self, pipe: _Pipe, pair: tuple[_Pipe, _Pipe], side: str, number: int, ended: threading.Event
    ) -> None:
        how = pipe.pump()
        with self._lock:
            first = not ended.is_set()
            ended.set()
            if first:
                dropped = sum(p.buffered for p in pair)
                self.events.append(
                    {
                        "time": time.time(),
                        "connection": number,
                        "closed_by": side,
                        "how": how,
                        "dropped": dropped,
                    }
                )
            for p in pair:
                if p in self._pipes:
                    self._pipes.remove(p)
        for p in pair:
            _shut(p.source)


def _shut(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)
    with contextlib.suppress(OSError):
        sock.close()


# --- the child processes' roles ------------------------------------------------------------------


class _Output:
    """A child's stdout as ``KIND {json}`` lines, each flushed as it is written."""

    def write(self, kind: str, **fields: Any) -> None:
        sys.stdout.write(f"{kind} {json.dumps(fields)}\n")
        sys.stdout.flush()


def _subscriber_role(options: dict[str, Any], stop: threading.Event) -> None:
    """A Site B's receiving end alone: a :class:`LightingSubscriber` that writes, for each
    message, its sequence, the send time in its header, the time its decode was done (mode
    ``decode``; ``header``: only the header read) and this process's CPU seconds, acknowledging
    each to ``ack`` when given; or (mode ``worker``) Site B's lighting thread itself,
    :class:`RemoteLightingWorker`, writing each lighting it applies."""
    settings = load_config(options["config"])
    keys = SubscriberKeys.load(options["keys"]) if options.get("keys") else None
    out = _Output()
    context = zmq.Context()
    ack = None
    if options.get("ack"):
        ack = context.socket(zmq.PUSH)
        ack.setsockopt(zmq.LINGER, 0)
        ack.connect(options["ack"])
    out.write("started", time=time.time())
    with LightingSubscriber(options["endpoint"], settings.sites, keys) as source:
        if options["mode"] == "worker":
            _apply_loop(source, settings, stop, out)
        else:
            _receive_loop(source, options["mode"] == "decode", ack, stop, out)
    if ack is not None:
        ack.close()
    context.term()
    out.write("end", cpu=_cpu_s())


def _receive_loop(
    source: LightingSubscriber, decoding: bool, ack: zmq.Socket | None, stop: threading.Event, out: _Output
) -> None:
    connected = refused = False
    while not stop.is_set():
        for frames in source.receive(0.1):
            buffers = [frame.buffer for frame in frames]
            try:
                if decoding:
                    message = decode(buffers)
                    sequence, sent, size = message.origin.sequence, message.origin.captured_s, message.nbytes
                else:
                    header = json.loads(bytes(buffers[0]))
                    sequence, sent, size = header["sequence"], header["captured"], message_bytes(buffers)
            except MessageError as error:
                out.write("rejected", reason=error.reason)
                continue
            out.write("msg", seq=sequence, sent=sent, done=time.time(), bytes=size, cpu=_cpu_s())
            if ack is not None:
                ack.send_string(str(sequence))
        if not connected and source.state.connected:
            connected = True
            out.write("connected", time=time.time())
        if not refused and source.state.refused:
            refused = True
            out.write("refused", time=time.time())


def _apply_loop(source: LightingSubscriber, settings: Settings, stop: threading.Event, out: _Output) -> None:
    worker: RemoteLightingWorker

    def applied(lighting: Lighting) -> None:
        report = worker.report()
        out.write(
            "applied",
            seq=report["sequence"],
            session=report["session"],
            captured=lighting.captured_s,
            time=time.time(),
        )

    worker = RemoteLightingWorker(source, settings, StageTimes(), Telemetry(None), RunResult(), stop, applied)
    worker.run()
    counts = worker.report()
    out.write("counts", **{key: counts[key] for key in ("received", "applied", "superseded", "duplicates")})


class _Acks:
    """The subscriber's acknowledgements (their sequence numbers), on a PULL socket."""

    def __init__(self, context: zmq.Context) -> None:
        self.socket = context.socket(zmq.PULL)
        self.socket.setsockopt(zmq.LINGER, 0)
        port = self.socket.bind_to_random_port("tcp://127.0.0.1")
        self.address = f"tcp://127.0.0.1:{port}"

    def wait(self, sequence: int, timeout_s: float) -> bool:
        """Whether ``sequence`` was acknowledged within ``timeout_s`` (older ones are passed over)."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            if self.socket.poll(round(left * 1000)) and int(self.socket.recv_string()) == sequence:
                return True
        return False


class _Stamper:
    """A ready message again with a new sequence and the send time as its capture time: the
    arrays' frames are reused as they are, only the header is made anew."""

    def __init__(self, frames: list[Any]) -> None:
        self.header = json.loads(bytes(memoryview(frames[0])))
        self.arrays = frames[1:]

    def __call__(self, sequence: int) -> list[Any]:
        header = {**self.header, "sequence": sequence, "captured": time.time()}
        return [json.dumps(header).encode(), *self.arrays]


def _publisher_role(options: dict[str, Any], stop: threading.Event) -> None:
    """A Site A's sending end alone: a :class:`LightingPublisher` sending the pickled real
    lighting again and again, each with a new sequence and its send time. Mode ``lockstep``:
    ``count`` messages, each once the subscriber acknowledged the one before. Mode ``rate``:
    after a line on stdin, ``hz`` a second for ``seconds``. Both first publish sequence 0, kept
    as the snapshot every late joiner gets. It writes the CPU and wall seconds of the run."""
    settings = load_config(options["config"])
    keys = PublisherKeys.load(options["keys"]) if options.get("keys") else None
    lighting = pickle.loads(Path(options["lighting"]).read_bytes())
    stamp = _Stamper(
        encode_lighting(lighting, Origin("bench", "bench-a", 0, time.time()), material=_material(settings))
    )
    out = _Output()
    context = zmq.Context()
    acks = _Acks(context)
    try:
        with LightingPublisher("tcp://127.0.0.1:0", settings.sites, keys) as publisher:
            out.write("address", address=publisher.address, ack=acks.address)
            first = stamp(0)
            publisher.publish(first)
            size = message_bytes(first)
            if options["mode"] == "lockstep":
                if not acks.wait(0, START_TIMEOUT_S):
                    raise StationError("the subscriber never acknowledged the first message")
                cpu, wall, lost = _cpu_s(), time.perf_counter(), 0
                for sequence in range(1, options["count"] + 1):
                    publisher.publish(stamp(sequence))
                    lost += not acks.wait(sequence, 5.0)
                sent = options["count"]
            else:
                sys.stdin.readline()
                cpu, wall, lost = _cpu_s(), time.perf_counter(), 0
                sent = round(options["seconds"] * options["hz"])
                base = publisher.stats.sent
                for sequence in range(1, sent + 1):
                    delay = wall + (sequence - 1) / options["hz"] - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    publisher.publish(stamp(sequence))
                _wait(
                    lambda: publisher.stats.sent >= base + sent or None,
                    5.0,
                    None,
                    "for the last message to go",
                )
            out.write(
                "result",
                cpu=_cpu_s() - cpu,
                wall=time.perf_counter() - wall,
                sent=sent,
                lost=lost,
                bytes=size,
            )
            sys.stdin.readline()  # the socket closes without linger: wait for SIGTERM, once all arrived
    finally:
        acks.socket.close()
        context.term()


def _updates_role(options: dict[str, Any], stop: threading.Event) -> None:
    """Site A's work per update in a process of its own: light a bracket (merge → specular),
    encode it and publish it to one subscriber, waiting for its acknowledgement; then encode
    and publish a ready lighting alone. Each part's milliseconds and the CPU seconds of each loop."""
    settings = load_config(options["config"])
    keys = PublisherKeys.load(options["keys"])
    with open_camera(URI) as camera:
        brackets = [camera.capture_bracket() for _ in range(BRACKETS)]
        pipeline = Pipeline(camera.factory_calibration(), settings)
    material = _material(settings)
    session = "bench-updates"

    def encode(lighting: Lighting, sequence: int) -> list[Any]:
        origin = Origin("bench", session, sequence, time.time())
        return encode_lighting(lighting, origin, material=material, payload=settings.sites.payload)

    out = _Output()
    context = zmq.Context()
    acks = _Acks(context)
    try:
        with LightingPublisher("tcp://127.0.0.1:0", settings.sites, keys) as publisher:
            out.write("address", address=publisher.address, ack=acks.address)
            for bracket in brackets[:2]:  # warm-up: the OpenCL builds and first touches
                lighting = pipeline.light(bracket, time.time())
            publisher.publish(encode(lighting, 0))
            if not acks.wait(0, START_TIMEOUT_S):
                raise StationError("the subscriber never acknowledged the first message")
            count = options["count"]
            full: dict[str, list[float]] = {"light": [], "encode": [], "send": [], "total": []}
            cpu, wall, lost = _cpu_s(), time.perf_counter(), 0
            for sequence in range(1, count + 1):
                begin = time.perf_counter()
                lighting = pipeline.light(brackets[sequence % BRACKETS], time.time())
                lit = time.perf_counter()
                frames = encode(lighting, sequence)
                encoded = time.perf_counter()
                publisher.publish(frames)
                lost += not acks.wait(sequence, 5.0)
                done = time.perf_counter()
                for name, ms in zip(
                    full, (lit - begin, encoded - lit, done - encoded, done - begin), strict=True
                ):
                    full[name].append(ms * 1e3)
            full_cpu, full_wall = _cpu_s() - cpu, time.perf_counter() - wall
            only: dict[str, list[float]] = {"encode": [], "send": [], "total": []}
            cpu, wall = _cpu_s(), time.perf_counter()
            for sequence in range(count + 1, 3 * count + 1):
                begin = time.perf_counter()
                frames = encode(lighting, sequence)
                encoded = time.perf_counter()
                publisher.publish(frames)
                lost += not acks.wait(sequence, 5.0)
                done = time.perf_counter()
                for name, ms in zip(only, (encoded - begin, done - encoded, done - begin), strict=True):
                    only[name].append(ms * 1e3)
            out.write(
                "result",
                full={name: statistics.median(ms) for name, ms in full.items()},
                full_cpu=full_cpu,
                full_wall=full_wall,
                full_count=count,
                only={name: statistics.median(ms) for name, ms in only.items()},
                only_cpu=_cpu_s() - cpu,
                only_wall=time.perf_counter() - wall,
                only_count=2 * count,
                lost=lost,
                bytes=message_bytes(frames),
                stages=pipeline.times.medians(),
                device=runtime(settings.kernels.device).device.describe(),
            )
    finally:
        acks.socket.close()
        context.term()


ROLES: dict[str, Callable[[dict[str, Any], threading.Event], None]] = {
    "subscriber": _subscriber_role,
    "publisher": _publisher_role,
    "updates": _updates_role,
}
"""The benchmark's own processes (``--child ROLE --child-options JSON``)."""


def _child(role: str, options: dict[str, Any]) -> None:
    """Run one role until it ends or SIGTERM: subscribers stop their loop on it; the others
    leave at once (their ``finally`` closes the sockets)."""
    stop = threading.Event()

    def terminate(signum: int, frame: object) -> None:
        stop.set()
        if role != "subscriber":
            raise SystemExit(0)

    signal.signal(signal.SIGTERM, terminate)
    ROLES[role](options, stop)


def _subscriber(
    procs: Processes,
    name: str,
    endpoint: str,
    config: Path,
    keys: Path | None,
    mode: str,
    ack: str | None = None,
) -> Child:
    return procs.start(
        name,
        _role(
            "subscriber",
            endpoint=endpoint,
            config=str(config),
            keys=None if keys is None else str(keys),
            mode=mode,
            ack=ack,
        ),
    )


# --- parts 1 and 4: Site B local and remote -------------------------------------------------------


def site_b_runs(
    procs: Processes, plan: Plan, keys: Path, config: Path, bar: Any
) -> dict[str, list[dict[str, Any]]]:
    """``repeats`` runs of Site B lit locally and remotely, taking turns: each run's summaries."""
    runs: dict[str, list[dict[str, Any]]] = {"local": [], "remote": []}
    for repeat in range(plan.repeats):
        for case in runs:
            bar.advance(0, f"Site B with {case} lighting, run {repeat + 1} of {plan.repeats}")
            runs[case].append(_site_b_run(procs, case, plan.seconds, keys, config))
            bar.step()
    return runs


def _site_b_run(procs: Processes, case: str, seconds: float, keys: Path, config: Path) -> dict[str, Any]:
    folder, tag = procs.folder, f"{case}{len(procs.children):02d}"
    summary = folder / f"{tag}-b.json"
    if case == "local":
        site_b = procs.start(f"{case}-b", site_b_argv(config, ["--camera", URI], seconds, summary))
        site_b.wait_exit(seconds + 120)
        return {"b": json.loads(summary.read_text()), "a": None, "opencl": _opencl(site_b)}
    a_summary = folder / f"{tag}-a.json"
    site_a, address = start_site_a(procs, f"{case}-a", keys / "site-a", config, summary=a_summary)
    try:
        lighting = ["--lighting", address, "--keys", str(keys / "site-b")]
        site_b = procs.start(f"{case}-b", site_b_argv(config, lighting, seconds, summary))
        site_b.wait_exit(seconds + 120)
    finally:
        site_a.stop()
    a = json.loads(a_summary.read_text()) if a_summary.is_file() else {"stage_ms": {}}
    return {"b": json.loads(summary.read_text()), "a": a, "opencl": _opencl(site_b)}


SITE_A_STAGES = ("merge", "unwrap", "lights", "specular")


def latency_table(runs: dict[str, list[dict[str, Any]]], plan: Plan) -> None:
    rows = []
    frame_ms = []
    for case, label in (("remote", "remote: Site A → Site B"), ("local", "local: one process")):
        figures = runs[case]
        latency = [run["b"]["lighting_latency_ms"] for run in figures]
        stages = [run["a"]["stage_ms"] if run["a"] else run["b"]["stage_ms"] for run in figures]
        site_a = _median([sum(s.get(name, 0.0) for name in SITE_A_STAGES) for s in stages])
        p50 = _median([entry["p50"] for entry in latency])
        frame_ms.append(1e3 / _median([run["b"]["fps"] for run in figures]))
        rows.append(
            [
                label,
                f"{_median([entry['count'] for entry in latency]):.0f}",
                f"{p50:.0f}",
                f"{_median([entry['p99'] for entry in latency]):.0f}",
                f"{site_a:.1f}",
                *(f"{_median([s.get(name) for s in stages]):.1f}" for name in SITE_A_STAGES),
                f"{p50 - site_a:.0f}",
            ]
        )
    print_table(
        f"1. Lighting latency: Site A's capture → the first Site B frame shaded with it done, ms; a new "
        f"lighting from every bracket ({LIGHTING_INTERVAL_S:g} s apart at least); medians of {plan.repeats} "
        f"runs of {plan.seconds:g} s",
        ("lighting", "updates", "p50", "p99", "Site A part", *SITE_A_STAGES, "rest of p50"),
        rows,
    )
    _note(
        "Updates: lightings Site B shaded with in a run. Site A part: the sum of Site A's stage medians from "
        "capture done to lights and specular map made (its summary's stage_ms; local: the same stages in "
        "Site B's process). Rest of p50: p50 minus that: encoding (table 2), publishing through CURVE, "
        "receiving and checking at Site B (remote), then the wait for Site B's next subject frame to start "
        f"and that frame's shading (a frame every {frame_ms[0]:.0f} ms remote, {frame_ms[1]:.0f} ms local). "
        "Each run's first sample is the lighting Site B started with, whose first frame also holds Site B's "
        "start-up (its OpenCL builds), and with a few dozen samples a run p99 is close to that one sample."
    )


def site_b_table(runs: dict[str, list[dict[str, Any]]], plan: Plan) -> None:
    figures = {}
    for case, summaries in runs.items():
        b = [run["b"] for run in summaries]
        figures[case] = (
            _median([s["fps"] for s in b]),
            _median([s["latency_ms"]["p50"] for s in b]),
            _median([s["latency_ms"]["p99"] for s in b]),
            " ".join(f"{s['fps']:.1f}" for s in b),
        )
    rows = [
        [case, f"{fps:.1f}", f"{p50:.1f}", f"{p99:.1f}", each]
        for case, (fps, p50, p99, each) in figures.items()
    ]
    local, remote = figures["local"], figures["remote"]
    rows.append(
        [
            "remote / local",
            f"{remote[0] / local[0]:.2f}",
            f"{remote[1] / local[1]:.2f}",
            f"{remote[2] / local[2]:.2f}",
            "",
        ]
    )
    opencl = sorted({run["opencl"] for summaries in runs.values() for run in summaries})
    print_table(
        f"4. Site B with local (--camera) against remote (--lighting, Site A a second process) lighting: "
        f"the fixture's subject into null: for {plan.seconds:g} s, medians of {plan.repeats} runs taking "
        "turns; frame latency = subject frame read → wall done",
        ("lighting", "fps", "p50 ms", "p99 ms", "each run's fps"),
        rows,
    )
    _note(
        f"Site B's OpenCL (its log): {'; '.join(opencl)}. On loopback both sites share this machine's "
        "cores: remote is Site A's process (its brackets, lights and CURVE) beside Site B's, local is the "
        "same work in one process, so the ratio is the cost of the split on one machine, not of a network."
    )


# --- part 3: the update rate of one core of Site A ------------------------------------------------


def update_rate(procs: Processes, plan: Plan, keys: Path, config: Path) -> None:
    core = procs.start(
        "updates", _role("updates", config=str(config), keys=str(keys / "site-a"), count=plan.updates)
    )
    subscriber = None
    try:
        address = core.wait_record("address", START_TIMEOUT_S)
        subscriber = _subscriber(
            procs, "updates-sub", address["address"], config, keys / "site-b", "header", address["ack"]
        )
        result = core.wait_record("result", START_TIMEOUT_S + 30 * plan.updates)
    finally:
        core.stop()
        if subscriber is not None:
            subscriber.stop()
    full, only = result["full"], result["only"]
    full_cpu = 1e3 * result["full_cpu"] / result["full_count"]
    only_cpu = 1e3 * result["only_cpu"] / result["only_count"]
    rows = [
        [
            "full update: light + encode + publish",
            f"{full['light']:.1f}",
            f"{full['encode']:.2f}",
            f"{full['send']:.2f}",
            f"{full['total']:.1f}",
            f"{1e3 / full['total']:.1f}",
            f"{full_cpu:.1f}",
            f"{1e3 / full_cpu:.1f}",
        ],
        [
            "publish a ready lighting: encode + publish",
            "",
            f"{only['encode']:.2f}",
            f"{only['send']:.2f}",
            f"{only['total']:.2f}",
            f"{1e3 / only['total']:.0f}",
            f"{only_cpu:.2f}",
            f"{1e3 / only_cpu:.0f}",
        ],
    ]
    stages = "  ".join(f"{name} {ms:.1f}" for name, ms in result["stages"].items())
    print_table(
        f"3. Site A's update rate, one process: medians of {plan.updates} full updates and "
        f"{2 * plan.updates} publishes, each of {result['bytes'] / 1e3:.0f} kB over CURVE to one "
        "subscriber process that acknowledges it before the next",
        (
            "update",
            "light ms",
            "encode ms",
            "send+ack ms",
            "total ms",
            "updates/s",
            "CPU ms",
            "updates/s/core",
        ),
        rows,
    )
    _note(
        f"Light: merge → unwrap → lights → specular map on a bracket already captured (stage medians "
        f"{stages}; the capture is the camera's, not the core's). Send+ack: from the hand-over to the "
        "publisher to the subscriber's acknowledgement, a round trip. CPU ms: the process's CPU time over "
        "the loop per update, every thread (OpenCL's, ZeroMQ's I/O and CURVE) included; updates/s/core "
        f"= 1000 / that. OpenCL: {result['device']}. Lost acknowledgements: {result['lost']}."
    )


# --- part 5: CURVE against plain TCP --------------------------------------------------------------


def _lockstep(
    procs: Processes, plan: Plan, config: Path, lighting: Path, keys: Path | None
) -> dict[str, float]:
    publisher_keys = None if keys is None else keys / "site-a"
    publisher = procs.start(
        "lockstep-pub",
        _role(
            "publisher",
            config=str(config),
            keys=None if publisher_keys is None else str(publisher_keys),
            lighting=str(lighting),
            mode="lockstep",
            count=plan.messages,
        ),
    )
    subscriber = None
    try:
        address = publisher.wait_record("address", START_TIMEOUT_S)
        subscriber_keys = None if keys is None else keys / "site-b"
        subscriber = _subscriber(
            procs, "lockstep-sub", address["address"], config, subscriber_keys, "header", address["ack"]
        )
        result = publisher.wait_record("result", START_TIMEOUT_S + 5 * plan.messages)
    finally:
        publisher.stop()
        if subscriber is not None:
            subscriber.stop()
    messages = [m for m in subscriber.records("msg") if m["seq"] >= 1]
    first, last = messages[0], messages[-1]
    received_mb = (len(messages) - 1) * result["bytes"] / MB
    return {
        "rate": result["sent"] / result["wall"],
        "mb_s": result["sent"] * result["bytes"] / MB / result["wall"],
        "publisher_ms_mb": 1e3 * result["cpu"] / (result["sent"] * result["bytes"] / MB),
        "subscriber_ms_mb": 1e3 * (last["cpu"] - first["cpu"]) / received_mb,
        "lost": result["lost"],
    }


def curve_cost(procs: Processes, plan: Plan, keys: Path, config: Path, lighting: Path, bar: Any) -> None:
    runs: dict[str, list[dict[str, float]]] = {"plain TCP": [], "CURVE": []}
    for repeat in range(plan.repeats):
        for name in runs:
            bar.advance(0, f"{name}, {plan.messages} messages, run {repeat + 1}")
            runs[name].append(_lockstep(procs, plan, config, lighting, keys if name == "CURVE" else None))
    bar.step()
    figures = {
        name: {key: _median([run[key] for run in each]) for key in each[0]} for name, each in runs.items()
    }
    rows = [
        [
            name,
            f"{f['rate']:.0f}",
            f"{f['mb_s']:.0f}",
            f"{f['publisher_ms_mb']:.2f}",
            f"{f['subscriber_ms_mb']:.2f}",
            f"{f['lost']:.0f}",
        ]
        for name, f in figures.items()
    ]
    plain, curve = figures["plain TCP"], figures["CURVE"]
    rows.append(
        [
            "CURVE − plain",
            "",
            "",
            f"{curve['publisher_ms_mb'] - plain['publisher_ms_mb']:+.2f}",
            f"{curve['subscriber_ms_mb'] - plain['subscriber_ms_mb']:+.2f}",
            "",
        ]
    )
    print_table(
        f"5. CURVE against plain TCP: {plan.messages} real lightings (the maps payload) from a publisher "
        "process to a subscriber process on loopback, one at a time (the next once the last was "
        f"acknowledged); medians of {plan.repeats}",
        ("transport", "msgs/s", "MB/s", "publisher CPU ms/MB", "subscriber CPU ms/MB", "lost"),
        rows,
    )
    _note(
        "CPU: getrusage in each process (every thread, ZeroMQ's I/O thread where CURVE encrypts and "
        "decrypts included) over the messages, per MB passed. The subscriber reads only each header (no "
        "decode) and acknowledges it; both ends do that same Python work per message with and without "
        "keys, so the last row is CURVE's own cost. msgs/s is a one-in-flight round trip, not a stream."
    )


# --- part 6: fan-out ------------------------------------------------------------------------------


def _fanout_run(
    procs: Processes, plan: Plan, keys: Path, config: Path, lighting: Path, count: int
) -> list[str]:
    publisher = procs.start(
        "fanout-pub",
        _role(
            "publisher",
            config=str(config),
            keys=str(keys / "site-a"),
            lighting=str(lighting),
            mode="rate",
            hz=plan.fanout_hz,
            seconds=plan.fanout_seconds,
        ),
        stdin=True,
    )
    subscribers: list[Child] = []
    try:
        address = publisher.wait_record("address", START_TIMEOUT_S)["address"]
        for index in range(count):
            subscribers.append(
                _subscriber(procs, f"fanout-sub{index}", address, config, keys / "site-b", "decode")
            )
        for subscriber in subscribers:  # each holds the snapshot (sequence 0): all connected
            subscriber.wait_record("msg", START_TIMEOUT_S)
        publisher.send("go")
        result = publisher.wait_record("result", plan.fanout_seconds + 30)
        last = result["sent"]
        with contextlib.suppress(StationError):  # one that missed it is counted below, not waited for
            _wait(lambda: all(_has(s, last) for s in subscribers) or None, 5.0, None, "for the last message")
    finally:
        publisher.stop()
        for subscriber in subscribers:
            subscriber.stop()
    latency_ms = [
        (m["done"] - m["sent"]) * 1e3
        for subscriber in subscribers
        for m in subscriber.records("msg")
        if m["seq"] >= 1
    ]
    p50, p99 = np.percentile(latency_ms, [50, 99]) if latency_ms else (float("nan"),) * 2
    delivered = len(latency_ms) / (result["sent"] * count)
    return [
        f"{count}",
        f"{result['sent']}",
        f"{100 * result['cpu'] / result['wall']:.1f}%",
        f"{1e3 * result['cpu'] / result['sent']:.1f}",
        f"{p50:.1f}",
        f"{p99:.1f}",
        f"{100 * delivered:.0f}%",
    ]


def _has(subscriber: Child, sequence: int) -> bool:
    return any(m["seq"] == sequence for m in subscriber.records("msg"))


def fanout(procs: Processes, plan: Plan, keys: Path, config: Path, lighting: Path, bar: Any) -> None:
    rows = []
    for count in plan.fanout:
        bar.advance(0, f"fan-out to {count} subscribers")
        rows.append(_fanout_run(procs, plan, keys, config, lighting, count))
        bar.step()
    print_table(
        f"6. Fan-out: one publisher process sends the real lighting over CURVE at {plan.fanout_hz:g}/s for "
        f"{plan.fanout_seconds:g} s to N subscriber processes, each receiving and decoding it",
        ("subscribers", "sent", "publisher CPU", "CPU ms/update", "latency p50 ms", "p99 ms", "delivered"),
        rows,
    )
    _note(
        "Publisher CPU: its process's CPU time (every thread: ZeroMQ encrypts once per subscriber) over the "
        "wall time of the sending, as a share of one core. Latency: the send time in the message's header "
        "to the subscriber's decode done (time.time(), one clock), over every subscriber's messages. The "
        "subscribers are lightweight (a LightingSubscriber and decode, no shading): 16 full Site Bs cannot "
        "run on this machine's cores, so this is the publisher's side of fan-out, and the subscribers' "
        "own load sits on the same cores."
    )


# --- part 7: faults -------------------------------------------------------------------------------


def _warm_records(path: Path) -> list[dict[str, Any]]:
    return [r for r in _telemetry(path) if r.get("warm")]


def _wall_check(records: list[dict[str, Any]]) -> str:
    fps = [r["fps"] for r in records]
    if not fps:
        return "no: no telemetry record after start-up"
    blank = sum(f <= 0 for f in fps)
    verdict = "yes" if not blank else "no"
    return f"{verdict}: fps > 0 in {len(fps) - blank} of {len(fps)} records (min {min(fps):.1f})"


def _stale_check(records: list[dict[str, Any]], since: float) -> str:
    stale = [r for r in records if r.get("lighting_stale")]
    if not stale:
        return "no record marked lighting_stale"
    return (
        f"yes: {len(stale)} records stale, the first {stale[0]['time'] - since:.1f} s after the fault began"
    )


def kill_fault(procs: Processes, plan: Plan, keys: Path, config: Path) -> list[list[str]]:
    """Kill Site A under a running Site B, restart it after ``down_s``, and see Site B recover."""
    folder = procs.folder
    telemetry = folder / "kill-telemetry.jsonl"
    site_a, address = start_site_a(procs, "kill-a", keys / "site-a", config)
    port = address.rsplit(":", 1)[1]
    lighting = ["--lighting", address, "--keys", str(keys / "site-b")]
    site_b = procs.start("kill-b", site_b_argv(config, lighting, 600, folder / "kill-b.json", telemetry))
    worker = _subscriber(procs, "kill-worker", address, config, keys / "site-b", "worker")
    _wait(lambda: len(_warm_records(telemetry)) >= 2 or None, START_TIMEOUT_S, site_b, "warm")
    worker.wait_record("applied", START_TIMEOUT_S)
    time.sleep(2.0)
    old = _warm_records(telemetry)[-1]["site_a"]["session"]
    killed_at = time.time()
    site_a.kill()
    time.sleep(plan.down_s)
    restarted_at = time.time()
    summary = folder / "kill-a2.json"
    site_a2, _ = start_site_a(
        procs, "kill-a2", keys / "site-a", config, bind=f"tcp://127.0.0.1:{port}", summary=summary
    )
    listening_s = time.time() - restarted_at

    def recovered(record: dict[str, Any]) -> bool:
        session = (record.get("site_a") or {}).get("session")
        return record["time"] > restarted_at and not record["lighting_stale"] and session not in (None, old)

    back = _wait(
        lambda: next((r for r in _telemetry(telemetry) if recovered(r)), None), 30.0, site_b, "recovered"
    )
    applied = worker.wait_record("applied", 30.0, lambda r: r["session"] != old and r["time"] > restarted_at)
    time.sleep(2.0)
    site_b.stop()
    worker.stop()
    site_a2.stop()
    startup = json.loads(summary.read_text())["startup_s"] if summary.is_file() else float("nan")
    records = _warm_records(telemetry)
    label = f"kill Site A (SIGKILL), restart after {plan.down_s:g} s"
    return [
        [label, "wall kept relighting", _wall_check(records)],
        ["", "stale shown", _stale_check(records, killed_at)],
        [
            "",
            "recovery after the restart",
            f"{applied['time'] - restarted_at:.2f} s to the first lighting of the new session applied "
            f"(Site B's lighting thread); telemetry: stale false again {back['time'] - restarted_at:.1f} s "
            "after (records once a second)",
        ],
        [
            "",
            "of which Site A",
            f"{listening_s:.2f} s from its start to listening (Python, imports, camera, tables; its "
            f"summary's start-up {startup:.2f} s), its first bracket captured "
            f"{applied['captured'] - restarted_at:.2f} s after the restart; the rest: its lighting, Site "
            "B's redial (0.1 s doubling to 1 s while Site A is away) and the trip",
        ],
    ]


def stall_fault(procs: Processes, plan: Plan, keys: Path, config: Path) -> tuple[list[list[str]], str]:
    """Stall the network between the sites (a :class:`HoldingProxy` that holds what it is sent)."""
    folder = procs.folder
    telemetry = folder / "stall-telemetry.jsonl"
    site_a, address = start_site_a(procs, "stall-a", keys / "site-a", config)
    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    with HoldingProxy((host, int(port))) as proxy:
        observer = _subscriber(procs, "stall-observer", address, config, keys / "site-b", "decode")
        worker = _subscriber(procs, "stall-worker", proxy.address, config, keys / "site-b", "worker")
        lighting = ["--lighting", proxy.address, "--keys", str(keys / "site-b")]
        site_b = procs.start(
            "stall-b", site_b_argv(config, lighting, 600, folder / "stall-b.json", telemetry)
        )
        _wait(lambda: len(_warm_records(telemetry)) >= 2 or None, START_TIMEOUT_S, site_b, "warm")
        _wait(lambda: len(worker.records("applied")) >= 2 or None, START_TIMEOUT_S, worker, "applying")
        time.sleep(1.5)
        held_at = time.time()
        proxy.hold()
        time.sleep(plan.stall_s)
        released_at = time.time()
        proxy.release()
        time.sleep(4.0)
        site_b.stop()
        worker.stop()
        observer.stop()
        site_a.stop()
        events = list(proxy.events)
    applied = worker.records("applied")
    seen = observer.records("msg")
    before = [a for a in applied if a["time"] < held_at]
    after = [a for a in applied if a["time"] >= released_at]
    if not after:
        raise StationError("Site B applied no lighting after the stall")
    first = after[0]

    def newest(at: float) -> int:
        return max((m["seq"] for m in seen if m["done"] <= at), default=-1)

    within = [a for a in after if a["time"] < released_at + 1.0]
    superseded = worker.records("counts")[-1]["superseded"] if worker.records("counts") else -1
    records = _warm_records(telemetry)
    closed = [e for e in events if held_at <= e["time"] <= released_at]
    by = sorted({e["closed_by"] for e in closed})
    sides = {"client": "Site B's side", "upstream": "Site A's side"}
    if closed:
        span = (
            f"{min(e['time'] for e in closed) - held_at:.1f}–{max(e['time'] for e in closed) - held_at:.1f} s"
        )
        happened = (
            f"{len(closed)} connections closed during the stall, {span} into it, by "
            f"{' and '.join(sides[side] for side in by)}, dropping "
            f"{sum(e['dropped'] for e in closed) / MB:.1f} MB the proxy held"
        )
    else:
        happened = "no connection closed during the stall"
    label = f"network stall {plan.stall_s:g} s (holding proxy)"
    rows = [
        [
            label,
            "first lighting Site B applied after",
            f"sequence {first['seq']}, {first['time'] - released_at:.2f} s after the release; Site A's "
            f"newest then {newest(first['time'])} (at the release {newest(released_at)}; the last before "
            f"the stall {before[-1]['seq'] if before else -1})",
        ],
        [
            "",
            "applied in the first second after",
            f"{len(within)}, of which {sum(a['seq'] >= newest(a['time']) for a in within)} Site A's newest "
            f"when applied; backlog messages skipped (superseded) in the whole run: {superseded}",
        ],
        ["", "the connections", happened],
        ["", "wall kept relighting", _wall_check(records)],
        ["", "stale shown", _stale_check(records, held_at)],
    ]
    if closed:
        what = (
            "the heartbeat timeout closed the connection, and with it the backlog the proxy held. Site B "
            "redialled at once; the proxy held the new connection's handshake until the release, then Site B "
            "subscribed again and Site A answered with its last-value snapshot, the newest lighting, not a "
            "backlog"
        )
    else:
        what = (
            "what the proxy held arrived at the release, and Site B's lighting thread skipped the backlog "
            "to its newest message (superseded)"
        )
    note = (
        f"The stall: heartbeats every {plan.heartbeat_s:g} s, a peer silent for "
        f"{plan.heartbeat_timeout_s:g} s is dropped. {happened[0].upper() + happened[1:]}: {what}. Site B's "
        "lighting thread (a RemoteLightingWorker in a process of its own, through the same proxy) timed each "
        "lighting applied; an observer straight to Site A gave Site A's newest."
    )
    return rows, note


def _key_folders(folder: Path, keys: Path) -> tuple[Path, Path]:
    """A Site B folder whose own pair is not on Site A's allow list (Site A's public key right), and
    a Site A folder whose pair is not the one Site B expects (Site B's key on its allow list)."""
    other = make_keys(folder / "other-keys")
    wrong_b = folder / "wrong-b"
    shutil.copytree(other / "site-b", wrong_b)
    shutil.copy(keys / "site-b" / "publisher.key", wrong_b / "publisher.key")
    wrong_a = folder / "wrong-a"
    shutil.copytree(make_keys(folder / "third-keys") / "site-a", wrong_a)
    shutil.copy(keys / "site-a" / "subscribers" / "site-b.key", wrong_a / "subscribers" / "site-b.key")
    return wrong_b, wrong_a


def key_faults(procs: Processes, keys: Path, config: Path) -> list[list[str]]:
    wrong_b, wrong_a = _key_folders(procs.folder, keys)
    cases = [
        ("subscriber with a wrong key", keys / "site-a", wrong_b, "is not on the allow list"),
        ("publisher with a wrong key", wrong_a, keys / "site-b", "failed the CURVE handshake"),
    ]
    started = []
    for index, (_, site_a_keys, site_b_keys, _) in enumerate(cases):
        site_a, address = start_site_a(procs, f"keys-a{index}", site_a_keys, config)
        started.append((site_a, _subscriber(procs, f"keys-b{index}", address, config, site_b_keys, "decode")))
    rows = []
    try:
        for (label, _, _, site_a_says), (site_a, subscriber) in zip(cases, started, strict=True):
            refused = subscriber.wait_record("refused", 20.0)
            begun = subscriber.wait_record("started", 1.0)
            time.sleep(0.5)
            a_log = _log_line(site_a.stderr(), site_a_says)
            b_log = _log_line(subscriber.stderr(), "refused this Site B")
            received = len(subscriber.records("msg"))
            rows += [
                [
                    label,
                    "refused",
                    f"{'yes' if received == 0 else 'no'}: {received} messages received; the handshake failed "
                    f"{1e3 * (refused['time'] - begun['time']):.0f} ms after the subscriber began to connect",
                ],
                ["", "logged by Site A", a_log],
                ["", "logged by Site B", b_log],
            ]
    finally:
        for site_a, subscriber in started:
            subscriber.stop()
            site_a.stop()
    return rows


def _log_line(text: str, wanted: str) -> str:
    line = next((line for line in text.splitlines() if wanted in line), None)
    if line is None:
        return f"no: nothing with {wanted!r} on stderr"
    line = re.sub(r"key \S{40}", "key …", line.removeprefix("station: "))
    return f"yes: {textwrap.shorten(line, 100, placeholder=' …')}"


def faults(procs: Processes, plan: Plan, keys: Path, config: Path, bar: Any) -> None:
    bar.advance(0, "fault: Site A killed and restarted")
    rows = kill_fault(procs, plan, keys, config)
    bar.step("fault: a network stall")
    stall_config = write_config(
        procs.folder / "stall.toml",
        heartbeat_s=plan.heartbeat_s,
        heartbeat_timeout_s=plan.heartbeat_timeout_s,
    )
    stall_rows, note = stall_fault(procs, plan, keys, stall_config)
    bar.step("fault: wrong keys")
    rows += stall_rows + key_faults(procs, keys, config)
    bar.step()
    print_table(
        "7. Faults: a real Site A (station publish) and a real Site B (station run --lighting, --telemetry)",
        ("fault", "check", "result"),
        rows,
    )
    _note(note)


# --- the whole benchmark -------------------------------------------------------------------------


def _machine() -> str:
    model = platform.processor()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    load = " ".join(f"{value:.2f}" for value in os.getloadavg())
    cpu = model or "unknown CPU"
    return f"{os.cpu_count()} CPUs, {cpu}, {platform.platform()}; load average {load} at the start"


def measure(plan: Plan) -> None:
    """Every part, its table printed as it is done."""
    began = time.perf_counter()
    machine = _machine()
    steps = 2 * plan.repeats + 6 + len(plan.fanout)
    with (
        tempfile.TemporaryDirectory(prefix="station-bench-sites-") as name,
        Processes(Path(name)) as procs,
        progress(steps, "sites") as bar,
    ):
        folder = Path(name)
        keys = make_keys(folder / "keys")
        config = write_config(folder / "sites.toml")
        settings = load_config(config)
        runs = site_b_runs(procs, plan, keys, config, bar)
        print(f"machine: {machine}", flush=True)
        print(f"OpenCL (Site B's log): {runs['remote'][0]['opencl']}", flush=True)
        latency_table(runs, plan)
        bar.advance(0, "bytes per update")
        lighting = fixture_lighting(settings)
        print_table(
            "2. Bytes per update of the fixture's lighting (360×180 maps, 128 median-cut lights), "
            f"medians of 20; OpenCL here: {runtime(settings.kernels.device).device.describe()}",
            (
                "payload",
                "maps dtype",
                "maps",
                "kB",
                "of maps/f16",
                "encode ms",
                "decode ms",
                "complete ms",
                "Site B ms",
            ),
            bytes_rows(bytes_per_update(lighting, settings)),
        )
        _note(
            "maps: the maps the message carries beside the light set (float64, bit-exact). complete: what "
            "Site B builds from the received environment before it can shade (LightingCompletion: the "
            "irradiance and prefiltered specular maps), blank where the message holds them. Site B ms: "
            "decode + complete per update, on Site B's lighting thread (not its shading thread)."
        )
        saved = folder / "lighting.pickle"
        saved.write_bytes(pickle.dumps(replace(lighting, hdr=None)))
        bar.step("update rate of Site A")
        update_rate(procs, plan, keys, config)
        bar.step()
        site_b_table(runs, plan)
        curve_cost(procs, plan, keys, config, saved, bar)
        fanout(procs, plan, keys, config, saved, bar)
        faults(procs, plan, keys, config, bar)
    load = " ".join(f"{value:.2f}" for value in os.getloadavg())
    print(f"\nfinished in {time.perf_counter() - began:.0f} s; load average {load} at the end", flush=True)


def main() -> None:
    parser = arguments(__doc__ or "", repeats=3)
    parser.set_defaults(repeats=None)
    parser.add_argument("--quick", action="store_true", help="about a minute: shorter runs, fewer of them")
    parser.add_argument(
        "--seconds", type=float, help="each Site B run of parts 1 and 4 (default 10; quick 4)"
    )
    parser.add_argument(
        "--child", choices=list(ROLES), help=argparse.SUPPRESS
    )  # the benchmark's own processes
    parser.add_argument("--child-options", default="{}", help=argparse.SUPPRESS)
    options = parse(parser)
    if options.child:
        _child(options.child, json.loads(options.child_options))
        return
    plan = (Plan.quick if options.quick else Plan.full)(options.repeats, options.seconds)
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))  # the processes are stopped
    try:
        measure(plan)
    except StationError as error:
        print(f"station bench sites: {error}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
