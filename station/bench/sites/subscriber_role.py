"""The ``subscriber`` child role: a Site B's receiving end alone, for parts 3, 5, 6 and 7 (one
process each, so its CPU time is its own), writing a record for each message it receives or
each lighting it applies."""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import zmq

from station.bench.sites.role_io import Output
from station.bench.sites.shared import cpu_s
from station.core.lighting_decode import decode
from station.core.lighting_message import MessageError, message_bytes
from station.core.products import Lighting
from station.core.timing import StageTimes
from station.loop.config import load_config
from station.loop.results import RunResult
from station.loop.settings import Settings
from station.loop.sites.keys import SubscriberKeys
from station.loop.sites.remote_worker import RemoteLightingWorker
from station.loop.sites.subscriber import LightingSubscriber
from station.loop.telemetry import Telemetry

__all__ = ["subscriber_role"]


def subscriber_role(options: dict[str, Any], stop: threading.Event) -> None:
    """A Site B's receiving end alone: a :class:`LightingSubscriber` that writes, for each
    message, its sequence, the send time in its header, the time its decode was done (mode
    ``decode``; ``header``: only the header read) and this process's CPU seconds, acknowledging
    each to ``ack`` when given; or (mode ``worker``) Site B's lighting thread itself,
    :class:`RemoteLightingWorker`, writing each lighting it applies."""
    settings = load_config(options["config"])
    keys = SubscriberKeys.load(options["keys"]) if options.get("keys") else None
    out = Output()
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
    out.write("end", cpu=cpu_s())


def _receive_loop(
    source: LightingSubscriber, decoding: bool, ack: zmq.Socket | None, stop: threading.Event, out: Output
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
            out.write("msg", seq=sequence, sent=sent, done=time.time(), bytes=size, cpu=cpu_s())
            if ack is not None:
                ack.send_string(str(sequence))
        if not connected and source.state.connected:
            connected = True
            out.write("connected", time=time.time())
        if not refused and source.state.refused:
            refused = True
            out.write("refused", time=time.time())


def _apply_loop(source: LightingSubscriber, settings: Settings, stop: threading.Event, out: Output) -> None:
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
