"""``station publish``: Site A's half of the loop, publishing each lighting to the Site Bs.

The probe camera's brackets go through :class:`~station.loop.lighting_worker.LightingWorker`
as they do on one machine (checks, merge, unwrap, lights, the specular map, reconnects), and
each good lighting is sent: a new one as a ``lighting`` message with the next sequence number,
an unchanged one (the pipeline's reuse) as a small ``confirm``, so the Site Bs know the light
still holds. Each start is a new session (a random id), so a Site B takes a restarted Site A's
sequence 1 as new. Start-up (camera, calibration, tables, socket) is timed apart from the
warm updates, as in ``station run``.
"""

from __future__ import annotations

import hashlib
import json
import secrets
import socket
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack, closing
from dataclasses import asdict, dataclass, field
from typing import Any

from station.core.calibration import Calibration
from station.core.errors import StationError
from station.core.lighting_message import Origin, encode_confirm, encode_lighting, message_bytes
from station.core.products import Lighting
from station.loop.lighting_worker import LightingWorker
from station.loop.pipeline import LightingStages, WarmStageTimes
from station.loop.results import RunResult
from station.loop.session import open_probe
from station.loop.settings import Settings
from station.loop.signals import stop_on_signals
from station.loop.sites.endpoints import check_endpoint
from station.loop.sites.keys import PublisherKeys
from station.loop.sites.publisher import LightingPublisher
from station.loop.telemetry import Telemetry

__all__ = ["PublishResult", "calibration_id", "publish_session"]

FORMAT = "station-publish-summary"
VERSION = 1


def calibration_id(calibration: Calibration) -> str:
    """A short id of a calibration's content, so a Site B can tell which one lit its lighting."""
    content = json.dumps(
        [calibration.response.table.tolist(), calibration.ball and calibration.ball.to_dict()], default=str
    )
    return hashlib.sha256(content.encode()).hexdigest()[:16]


@dataclass
class PublishResult:
    """What one ``station publish`` did, kept up to date while it runs."""

    address: str = ""
    session: str = ""
    lightings: int = 0
    confirms: int = 0
    last_bytes: int = 0
    startup_s: float = 0.0
    elapsed_s: float = 0.0
    run: RunResult = field(default_factory=RunResult)
    publisher: dict[str, Any] = field(default_factory=dict)
    stage_ms: dict[str, float] = field(default_factory=dict)
    """Warm medians per stage (each stage's first run left out, as in ``station run``)."""
    first_ms: dict[str, float] = field(default_factory=dict)
    """Each stage's first run (start-up: OpenCL builds, first touches)."""

    def summary(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "address": self.address,
            "session": self.session,
            "lightings": self.lightings,
            "confirms": self.confirms,
            "bytes_per_lighting": self.last_bytes,
            "brackets_discarded": self.run.brackets_discarded,
            "camera_reconnects": self.run.camera_reconnects,
            "startup_s": round(self.startup_s, 3),
            "elapsed_s": round(self.elapsed_s, 3),
            "stage_ms": {name: round(ms, 3) for name, ms in self.stage_ms.items()},
            "first_ms": {name: round(ms, 3) for name, ms in self.first_ms.items()},
            "publisher": self.publisher,
            "interrupted": self.run.stopped_by is not None,
        }

    def describe(self) -> str:
        p = self.publisher
        rows = [
            ("published", f"{self.address}, session {self.session}"),
            ("start-up", f"{self.startup_s:.2f} s"),
            (
                "lighting",
                f"{self.lightings} lightings ({self.last_bytes / 1e3:.0f} kB each), "
                f"{self.confirms} confirms, {self.run.brackets_discarded} brackets discarded, "
                f"{self.run.camera_reconnects} reconnects",
            ),
            ("stages (ms)", "  ".join(f"{name} {ms:.1f}" for name, ms in self.stage_ms.items())),
            (
                "Site Bs",
                f"{len(p.get('connections', ()))} connections open at the end, {p.get('snapshots', 0)} "
                f"snapshots for late joiners, {p.get('refused', 0)} refused",
            ),
        ]
        width = max(len(name) for name, _ in rows)
        return "\n".join(f"{name:<{width}}  {text}" for name, text in rows)


class _Sender:
    """Turns each good lighting into a message for the publisher."""

    def __init__(
        self, publisher: LightingPublisher, settings: Settings, calibration: str, result: PublishResult
    ) -> None:
        self.publisher, self.settings, self.result = publisher, settings, result
        self.site = settings.sites.site or socket.gethostname()
        self.calibration = calibration
        self.material = {
            **asdict(settings.material),
            "diffuse": settings.relight.diffuse,
            "specular": settings.relight.specular,
        }
        self.sequence = 0
        self.worker: LightingWorker | None = None

    def __call__(self, lighting: Lighting) -> None:
        if lighting.reused:
            self.publisher.publish(encode_confirm(self._origin(lighting)), keep=False)
            self.result.confirms += 1
            return
        self.sequence += 1
        origin = self._origin(lighting)
        sites = self.settings.sites
        frames = encode_lighting(
            lighting, origin, material=self.material, payload=sites.payload, maps_dtype=sites.maps_dtype
        )
        self.publisher.publish(frames)
        self.result.lightings += 1
        self.result.last_bytes = message_bytes(frames)

    def _origin(self, lighting: Lighting) -> Origin:
        worker = self.worker
        return Origin(
            self.site,
            self.result.session,
            self.sequence,
            lighting.captured_s if lighting.captured_s is not None else time.time(),
            self.calibration,
            worker.camera_state if worker is not None else "ok",
            worker.exposures if worker is not None else (),
            self.settings.run.lighting_interval_s,
        )


def publish_session(
    settings: Settings,
    *,
    on_status: Callable[[str], None] | None = None,
    on_address: Callable[[str], None] | None = None,
) -> PublishResult:
    """Run Site A as ``settings`` say until the camera ends, ``seconds`` pass or a stop;
    ``on_address`` gets the address bound (the port chosen for ``tcp://HOST:0``) once it listens."""
    run, sites = settings.run, settings.sites
    if not run.camera:
        raise StationError("station publish needs --camera URI (or [run] camera in --config)")
    started = time.perf_counter()
    result = PublishResult(session=secrets.token_hex(8))
    stop = threading.Event()
    with ExitStack() as stack:
        keys = PublisherKeys.load(sites.keys) if sites.keys else None
        check_endpoint(sites.bind, role="bind", keys=keys is not None)  # before any device opens
        camera, calibration = open_probe(stack, run.camera, run.calib)
        stages = LightingStages(calibration, settings, WarmStageTimes())
        publisher = stack.enter_context(LightingPublisher(sites.bind, sites, keys))
        result.address = publisher.address
        if on_address is not None:
            on_address(result.address)
        telemetry = stack.enter_context(closing(Telemetry(None)))
        sender = _Sender(publisher, settings, calibration_id(calibration), result)
        worker = LightingWorker(camera, stages, run, telemetry, result.run, stop, sender)
        sender.worker = worker
        result.startup_s = time.perf_counter() - started
        ticker = threading.Thread(
            target=_tick, args=(result, publisher, stages, stop, on_status), name="status", daemon=True
        )
        ticker.start()
        deadline = None if run.seconds is None else threading.Timer(run.seconds, stop.set)
        if deadline is not None:
            deadline.daemon = True
            deadline.start()
        with stop_on_signals(lambda reason: _stop(result, stop, reason)):
            try:
                worker.run()
            except KeyboardInterrupt:
                _stop(result, stop, "interrupt")
            finally:
                stop.set()
                if deadline is not None:
                    deadline.cancel()
                ticker.join(timeout=2)
                result.stage_ms = stages.times.medians()
                result.first_ms = dict(stages.times.first_ms)
                result.publisher = _publisher_report(publisher)
                result.elapsed_s = time.perf_counter() - started
    return result


def _stop(result: PublishResult, stop: threading.Event, reason: str) -> None:
    if result.run.stopped_by is None:
        result.run.stopped_by = reason
    stop.set()


def _publisher_report(publisher: LightingPublisher) -> dict[str, Any]:
    stats = publisher.stats
    return {
        "sent": stats.sent,
        "bytes_sent": stats.bytes_sent,
        "snapshots": stats.snapshots,
        "connections": sorted(stats.connections),
        "refused": stats.refused,
    }


def _tick(
    result: PublishResult,
    publisher: LightingPublisher,
    stages: LightingStages,
    stop: threading.Event,
    on_status: Callable[[str], None] | None,
) -> None:
    """The once-a-second status line."""
    while not stop.wait(1.0):
        if on_status is None:
            continue
        stats = publisher.stats
        ms = " ".join(f"{name} {value:.1f}" for name, value in stages.times.medians().items())
        on_status(
            f"{result.lightings} lightings, {result.confirms} confirms, "
            f"{len(stats.connections)} connections open, {stats.refused} refused, "
            f"discarded {result.run.brackets_discarded} | ms: {ms}"
        )
