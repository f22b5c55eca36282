"""``station record`` and ``station replay``: make fixtures from any sources, and check them.

A camera source records ``frames`` brackets; a subject source records ``frames``
frames; Site A's lighting (``tcp://HOST:PORT`` or ``ipc://PATH``, ``station publish``) records
``frames`` messages, lightings and confirms alike, each byte for byte as received and stamped
with its receive time, into a lighting stream that Site B replays
(:class:`~station.drivers.replay.ReplayLighting`). Sources that know their ground truth (the
fakes) also store it: the true radiance image and response of a camera, the analytic normals of
a subject, and a ``calib.json`` built from the first camera's truth. An ``--out`` ending in
``.bag`` records one ``realsense://`` camera with librealsense's own recorder instead
(:func:`~station.drivers.realsense.record_realsense`), which refuses a ``.db3``.

A recording stopped by Ctrl-C or SIGTERM (which :mod:`station.entry` turns into an
exception from the first instruction), or failing, leaves nothing: the fixture writer
removes its hidden work folder as the exception unwinds. Checking a fixture reads one
bracket, frame or message at a time, so its memory does not grow with the recording's length;
every recorded lighting message must decode as Site B decodes it.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from station.core.errors import EndOfStream, FixtureError, StationError
from station.core.lighting_decode import decode
from station.core.lighting_message import Confirm, MessageError
from station.drivers.camera import Camera, DepthSource
from station.drivers.fixture import MAX_BRACKETS, Fixture, FixtureWriter
from station.drivers.realsense import record_realsense
from station.drivers.realsense_feeds import RECORDING_SUFFIXES
from station.drivers.replay import MAX_GAP_S, ReplayCamera, ReplayLighting, ReplaySubject
from station.loop.settings import RunSettings, SitesSettings
from station.loop.sites.lighting_sources import open_lighting
from station.loop.sites.remote_worker import POLL_S, MessageSource
from station.loop.subjects import open_source

__all__ = ["record", "verify_fixture"]


def record(
    sources: Sequence[str],
    frames: int,
    out: str | Path,
    *,
    brackets: int | None = None,
    exposures_s: Sequence[float] | None = None,
    overwrite: bool = False,
    keys: str | None = None,
    lighting_timeout_s: float = RunSettings.first_lighting_timeout_s,
) -> Path:
    """Record ``frames`` frames of each subject and messages of each lighting source, and
    ``brackets`` (default ``frames``) of each camera. ``keys`` is Site B's key folder, for a
    lighting source off this machine; a lighting source silent for ``lighting_timeout_s`` fails
    the recording."""
    brackets = frames if brackets is None else brackets
    if frames < 1 or brackets < 1:
        raise StationError(f"--frames {frames} and --brackets {brackets} must be at least 1")
    if Path(out).suffix in RECORDING_SUFFIXES:
        return _record_realsense(sources, frames, out, overwrite)
    with ExitStack() as stack:
        opened = [stack.enter_context(_open(text, keys)) for text in sources]
        writer = stack.enter_context(FixtureWriter(out, overwrite=overwrite))
        calibrated = False
        counts = {"camera": 0, "subject": 0, "lighting": 0}
        for text, source in zip(sources, opened, strict=True):
            kind = _kind(source)
            name = f"{kind}{counts[kind]}"
            counts[kind] += 1
            if isinstance(source, Camera):
                calibration = source.factory_calibration()
                if calibration is not None and not calibrated:
                    writer.add_calibration(calibration)
                    calibrated = True
                _record_camera(writer, name, text, source, brackets, exposures_s)
            elif kind == "subject":
                _record_subject(writer, name, text, source, frames)
            else:
                _record_lighting(writer, name, text, source, frames, lighting_timeout_s)
    return Path(out)


def _record_realsense(sources: Sequence[str], frames: int, out: str | Path, overwrite: bool) -> Path:
    """One ``realsense://`` camera into librealsense's own recording, which holds nothing else."""
    if len(sources) != 1 or not sources[0].startswith("realsense://"):
        raise StationError(
            f"{out} is a RealSense recording, which holds one realsense:// camera and nothing else; "
            "record the other sources into a fixture folder or a file of their own"
        )
    return record_realsense(sources[0], frames, out, overwrite=overwrite)


def _open(text: str, keys: str | None) -> AbstractContextManager[Any]:
    """The source ``text`` names: Site A's lighting (``tcp://``, ``ipc://``), else a camera or
    a subject (:func:`~station.drivers.sources.open_source`)."""
    if text.startswith(("tcp://", "ipc://")):
        return open_lighting(text, SitesSettings(keys=keys), option="--source")
    return open_source(text)


def _kind(source: object) -> str:
    if isinstance(source, Camera):
        return "camera"
    return "subject" if isinstance(source, DepthSource) else "lighting"


def _record_camera(
    writer: FixtureWriter, name: str, uri: str, camera: Camera, frames: int, exposures_s
) -> None:
    info: dict = {"source_id": camera.source_id, "exposure_latency": camera.exposure_latency}
    truth = getattr(camera, "truth", None)
    if truth is not None:
        info["truth"] = {
            "radiance": writer.add_truth_image(name, "radiance", truth.radiance),
            "ball_mask": writer.add_truth_image(name, "ball_mask", truth.ball_mask.astype(np.uint8) * 255),
            "response": {"gamma": list(truth.response.gamma), "shoulder": list(truth.response.shoulder)},
            "sensitivity": truth.sensitivity,
            "full_well": truth.full_well,
            "read_noise": truth.read_noise,
            "ball": truth.ball.to_dict(),
            "intrinsics": truth.intrinsics.to_dict(),
        }
    writer.add_stream(name, "camera", uri, **info)
    for _ in range(frames):
        try:
            writer.add_bracket(name, camera.capture_bracket(exposures_s))
        except EndOfStream:
            break


def _record_subject(writer: FixtureWriter, name: str, uri: str, source, frames: int) -> None:
    writer.add_stream(name, "subject", uri, source_id=source.source_id)
    for _ in range(frames):
        try:
            frame = source.read()
        except EndOfStream:
            break
        truth = getattr(source, "truth", None)
        writer.add_subject_frame(name, frame, None if truth is None else truth.normals)


def _record_lighting(
    writer: FixtureWriter, name: str, uri: str, source: MessageSource, messages: int, timeout_s: float
) -> None:
    """Store ``messages`` messages as they come, each stamped with its receive time; refused
    when none comes for ``timeout_s``."""
    writer.add_stream(name, "lighting", uri, source_id=source.source_id)
    received_s = _receive_clock()
    recorded = 0
    last_heard = time.monotonic()
    while recorded < messages:
        try:
            batch = source.receive(POLL_S)[: messages - recorded]
        except EndOfStream:
            break
        if batch:
            last_heard, stamp = time.monotonic(), received_s()
            for frames in batch:
                writer.add_lighting_message(name, frames, stamp)
            recorded += len(batch)
        elif time.monotonic() - last_heard > timeout_s:
            after = f" after {recorded} of {messages} messages" if recorded else ""
            heard = "it is not reachable" if not source.connected else "it is connected but sent nothing"
            raise StationError(
                f"no lighting message came from {source.source_id} for {timeout_s:g} s{after} ({heard}); "
                "is station publish running there, and do the keys match?"
            )


def _receive_clock() -> Callable[[], float]:
    """Epoch seconds that never go back (the wall clock at the start, then the monotonic one),
    as a fixture's timestamps must."""
    start_wall, start = time.time(), time.monotonic()
    return lambda: start_wall + (time.monotonic() - start)


def verify_fixture(path: str | Path, *, pace: bool = False, max_brackets: int = MAX_BRACKETS) -> list[str]:
    """Read every frame of every stream, the truth images and ``calib.json`` (checking each
    file) and describe each stream in a line, then the calibration."""
    fixture = Fixture(path, max_brackets=max_brackets)
    lines = []
    for name, stream in fixture.streams.items():
        describe = _DESCRIBERS[stream["kind"]]
        lines.append(f"{name}: {describe(fixture, name, pace, max_brackets)}, from {stream.get('uri')}")
        for field in ("radiance", "ball_mask"):
            if field in stream.get("truth", {}):
                fixture.read(stream["truth"][field])
    calibration = fixture.calibration()
    if calibration is not None:
        lines.append(f"calib.json: {calibration.response.bit_depth}-bit response, from {calibration.source}")
    return lines


def _describe_camera(fixture: Fixture, name: str, pace: bool, max_brackets: int) -> str:
    """One bracket at a time: only the first bracket's shape and the exposure times are kept."""
    camera = ReplayCamera(str(fixture.path), stream=name, pace=pace, max_brackets=max_brackets)
    count = fixture.count(name)
    if not count:
        return "no brackets"
    first = camera.capture_bracket()
    times = set(first.exposures_s)
    for _ in range(count - 1):
        times.update(camera.capture_bracket().exposures_s)
    height, width = first.frames[0].pixels.shape[:2]
    return (
        f"{count} brackets of {len(first.frames)} exposures ({min(times):.3g} to {max(times):.3g} s), "
        f"{first.bit_depth}-bit {width}×{height}"
    )


def _describe_subject(fixture: Fixture, name: str, pace: bool, max_brackets: int) -> str:
    """One frame at a time: only the first frame's shape and the last timestamp are kept."""
    subject = ReplaySubject(str(fixture.path), stream=name, pace=pace, max_brackets=max_brackets)
    count = fixture.count(name)
    if not count:
        return "no subject frames"
    first = subject.read()
    last_s = first.timestamp_s
    for _ in range(count - 1):
        last_s = subject.read().timestamp_s
    span = last_s - first.timestamp_s
    rate = (count - 1) / span if span > 0 else 0.0
    height, width = first.depth_m.shape
    return f"{count} subject frames, {width}×{height}, recorded at {rate:.1f} fps"


def _describe_lighting(fixture: Fixture, name: str, pace: bool, max_brackets: int) -> str:
    """Each message decoded as Site B decodes it, one batch at a time; a message that does not
    decode refuses the fixture, naming it."""
    replay = ReplayLighting(str(fixture.path), stream=name, pace=pace, max_brackets=max_brackets)
    kinds: Counter[str] = Counter()
    while True:
        try:
            batch = replay.receive(MAX_GAP_S)
        except EndOfStream:
            break
        for frames in batch:
            index = kinds.total()
            try:
                message = decode(frames)
            except MessageError as error:
                raise FixtureError(
                    f"fixture {fixture.path}: message {index} of lighting stream {name!r} does not decode "
                    f"({error})"
                ) from None
            kinds["confirm" if isinstance(message, Confirm) else "lighting"] += 1
    if not kinds:
        return "no lighting messages"
    times = fixture.timestamps(name)
    return (
        f"{kinds.total()} lighting messages ({kinds['lighting']} lightings, {kinds['confirm']} confirms), "
        f"received over {times[-1] - times[0]:.1f} s"
    )


_DESCRIBERS: dict[str, Callable[[Fixture, str, bool, int], str]] = {
    "camera": _describe_camera,
    "subject": _describe_subject,
    "lighting": _describe_lighting,
}
"""How ``station replay`` reads and describes each kind of stream."""
