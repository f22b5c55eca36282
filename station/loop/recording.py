"""``station record`` and ``station replay``: make fixtures from any sources, and check them.

A camera source records ``frames`` brackets; a subject source records ``frames``
frames. Sources that know their ground truth (the fakes) also store it: the true
radiance image and response of a camera, the analytic normals of a subject, and a
``calib.json`` built from the first camera's truth.

A recording stopped by Ctrl-C or SIGTERM (which :mod:`station.entry` turns into an
exception from the first instruction), or failing, leaves nothing: the fixture writer
removes its hidden work folder as the exception unwinds. Checking a fixture reads one
bracket or frame at a time, so its memory does not grow with the recording's length.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from station.core.errors import EndOfStream, StationError
from station.drivers.camera import Camera
from station.drivers.fixture import MAX_BRACKETS, Fixture, FixtureWriter
from station.drivers.replay import ReplayCamera, ReplaySubject
from station.drivers.sources import open_source

__all__ = ["record", "verify_fixture"]


def record(
    sources: Sequence[str],
    frames: int,
    out: str | Path,
    *,
    brackets: int | None = None,
    exposures_s: Sequence[float] | None = None,
    overwrite: bool = False,
) -> Path:
    """Record ``frames`` frames of each subject and ``brackets`` (default ``frames``) of each camera."""
    brackets = frames if brackets is None else brackets
    if frames < 1 or brackets < 1:
        raise StationError(f"--frames {frames} and --brackets {brackets} must be at least 1")
    with ExitStack() as stack:
        opened = [stack.enter_context(open_source(text)) for text in sources]
        writer = stack.enter_context(FixtureWriter(out, overwrite=overwrite))
        calibrated = False
        counts = {"camera": 0, "subject": 0}
        for text, source in zip(sources, opened, strict=True):
            kind = "camera" if isinstance(source, Camera) else "subject"
            name = f"{kind}{counts[kind]}"
            counts[kind] += 1
            if isinstance(source, Camera):
                calibration = source.factory_calibration()
                if calibration is not None and not calibrated:
                    writer.add_calibration(calibration)
                    calibrated = True
                _record_camera(writer, name, text, source, brackets, exposures_s)
            else:
                _record_subject(writer, name, text, source, frames)
    return Path(out)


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


def verify_fixture(path: str | Path, *, pace: bool = False, max_brackets: int = MAX_BRACKETS) -> list[str]:
    """Read every frame of every stream, the truth images and ``calib.json`` (checking each
    file) and describe each stream in a line, then the calibration."""
    fixture = Fixture(path, max_brackets=max_brackets)
    lines = []
    for name, stream in fixture.streams.items():
        describe = _describe_camera if stream["kind"] == "camera" else _describe_subject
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
