"""The fixture format: recorded brackets, subject frames and lighting messages, with the fakes'
ground truth.

A fixture is a folder holding ``manifest.json`` and image files:

- codes as 8- or 16-bit PNG (the raw code values, whatever the sensor's bit depth);
- depth, texture and radiance as float32 EXR (NaN kept as NaN), true normals as half EXR;
- masks as 8-bit PNG (0 or 255);
- lighting messages as ``.msg`` files, one a message: its frames' bytes one after the other,
  exactly as received, the frames' lengths in the message's record;
- ``calib.json``, a calibration, where the first camera knew one.

The manifest (``format`` "station-fixture", ``version`` 1) lists the streams in
recording order. A camera stream holds brackets of frame records (file, exposure_s,
gain, timestamp_s, sequence, bit_depth, source_id); a subject stream holds frame
records (depth, texture, mask, timestamp_s, sequence, and truth_normals when the
source knew them) and the intrinsics; a lighting stream holds message records (file,
frame_bytes: the length of each frame in order, timestamp_s: when it was received). Each stream
may carry a ``truth`` object.
Every file's size and SHA-256 are listed, ``calib.json``'s included, so a truncated or
altered file is caught by name.

A manifest is untrusted input: :func:`~.fixture_manifest.check_manifest` checks all of it
when the fixture is opened, and every file is read through :mod:`~.confined`, so no name
in it reaches outside the fixture's folder, through ``..``, an absolute path or a symbolic
link (the manifest itself included). A fixture recorded before ``calib.json`` was
checksummed is refused when its calibration is read, with a sentence saying to re-record it.

The writer fills a hidden sibling folder and renames it into place; a recording that fails
or is interrupted removes that folder, so it leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from station.core.atomic import atomic_folder
from station.core.calibration import Calibration
from station.core.errors import FixtureError, StationError
from station.core.formats import load_versioned, save_versioned
from station.core.frames import Bracket, Frame, Intrinsics, SubjectFrame
from station.core.imageio import read_image, write_image
from station.core.lighting_message import MAX_MESSAGE_BYTES
from station.drivers.confined import Refused, digest_inside, size_inside
from station.drivers.fixture_manifest import (
    MANIFEST_BYTES_PER_BRACKET,
    MAX_BRACKETS,
    MAX_MESSAGE_FRAMES,
    RECORDS,
    check_manifest,
)

__all__ = ["CALIBRATION_FILE", "FORMAT", "MAX_BRACKETS", "VERSION", "Fixture", "FixtureWriter"]

FORMAT = "station-fixture"
VERSION = 1
MANIFEST = "manifest.json"
CALIBRATION_FILE = "calib.json"
"""A camera calibration recorded beside the streams (for fakes, their ground truth)."""


class FixtureWriter:
    """Builds a fixture folder; use as a context manager, then it appears at ``path`` complete."""

    def __init__(self, path: str | Path, *, overwrite: bool = False) -> None:
        self.path = Path(path)
        advice = "choose a new folder or pass --overwrite"
        if self.path.exists() and not overwrite:
            raise StationError(f"{self.path} already exists; {advice}")
        self.overwrite = overwrite
        self.streams: dict[str, dict[str, Any]] = {}
        self.files: dict[str, dict[str, Any]] = {}
        self._folder = atomic_folder(self.path, overwrite=overwrite, advice=advice)
        """The hidden work folder, renamed into place once the manifest is written."""

    def __enter__(self) -> FixtureWriter:
        self.work = self._folder.__enter__()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Write the manifest and put the finished folder in place (an overwritten one is set
        aside first and removed after); on any exception (Ctrl-C included) remove it."""
        if exc_type is None:
            try:
                save_versioned(
                    self.work / MANIFEST,
                    FORMAT,
                    VERSION,
                    {"streams": self.streams, "files": self.files},
                    indent=1,
                )
            except BaseException as error:
                self._folder.__exit__(type(error), error, error.__traceback__)
                raise
        self._folder.__exit__(exc_type, exc, tb)

    def _write(self, relative: str, pixels: np.ndarray) -> str:
        target = self.work / relative
        target.parent.mkdir(mode=0o755, exist_ok=True)
        write_image(target, pixels)
        self._list(relative)
        return relative

    def _list(self, relative: str) -> None:
        """Enter a written file's size and checksum in the manifest's files table."""
        data = (self.work / relative).read_bytes()
        self.files[relative] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}

    def add_stream(self, name: str, kind: str, uri: str, **info: Any) -> None:
        if name in self.streams:
            raise StationError(f"stream {name!r} is recorded twice")
        entry: dict[str, Any] = {"kind": kind, "uri": uri, **info}
        entry[RECORDS[kind]] = []
        self.streams[name] = entry

    def add_bracket(self, stream: str, bracket: Bracket) -> None:
        records = []
        index = len(self.streams[stream]["brackets"])
        for k, frame in enumerate(bracket.frames):
            records.append(
                {
                    "file": self._write(f"{stream}/{index:06d}_{k}.png", frame.pixels),
                    "exposure_s": frame.exposure_s,
                    "gain": frame.gain,
                    "timestamp_s": frame.timestamp_s,
                    "sequence": frame.sequence,
                    "bit_depth": frame.bit_depth,
                    "source_id": frame.source_id,
                }
            )
        self.streams[stream]["brackets"].append(records)

    def add_subject_frame(self, stream: str, frame: SubjectFrame, truth_normals: np.ndarray | None) -> None:
        index = len(self.streams[stream]["frames"])
        self.streams[stream].setdefault("intrinsics", frame.intrinsics.to_dict())
        stem = f"{stream}/{index:06d}"
        record = {
            "depth": self._write(f"{stem}_depth.exr", frame.depth_m.astype(np.float32)),
            "texture": self._write(f"{stem}_texture.exr", frame.texture_rgb.astype(np.float32)),
            "mask": self._write(f"{stem}_mask.png", frame.mask.astype(np.uint8) * 255),
            "timestamp_s": frame.timestamp_s,
            "sequence": frame.sequence,
            "source_id": frame.source_id,
        }
        if truth_normals is not None:
            # Half floats keep unit normals to within 0.03°, plenty for truth, at half the size.
            record["truth_normals"] = self._write(f"{stem}_normals.exr", truth_normals.astype(np.float16))
        self.streams[stream]["frames"].append(record)

    def add_lighting_message(self, stream: str, frames: Sequence[Any], timestamp_s: float) -> None:
        """Store one received message, its frames (bytes-like: bytes, arrays, ``zmq.Frame``)
        byte for byte, refused when a fixture could not hold it (:func:`check_manifest`)."""
        views = [memoryview(frame).cast("B") for frame in frames]
        total = sum(view.nbytes for view in views)
        if not 1 <= len(views) <= MAX_MESSAGE_FRAMES or total > MAX_MESSAGE_BYTES:
            raise StationError(
                f"a lighting message of {len(views)} frames and {total} bytes cannot be recorded (a "
                f"fixture holds 1 to {MAX_MESSAGE_FRAMES} frames and at most {MAX_MESSAGE_BYTES} bytes)"
            )
        messages = self.streams[stream]["messages"]
        relative = f"{stream}/{len(messages):06d}.msg"
        target = self.work / relative
        target.parent.mkdir(mode=0o755, exist_ok=True)
        with open(target, "wb") as file:
            for view in views:
                file.write(view)
        self._list(relative)
        messages.append(
            {"file": relative, "frame_bytes": [view.nbytes for view in views], "timestamp_s": timestamp_s}
        )

    def add_calibration(self, calibration: Calibration) -> None:
        calibration.save(self.work / CALIBRATION_FILE)
        self._list(CALIBRATION_FILE)

    def add_truth_image(self, stream: str, name: str, pixels: np.ndarray) -> str:
        """Store a ground-truth image for ``stream`` and return its path in the fixture."""
        suffix = ".exr" if pixels.dtype.kind == "f" else ".png"
        return self._write(f"truth/{stream}_{name}{suffix}", pixels)


class Fixture:
    """A fixture folder opened for reading: its manifest is checked whole on opening, and every
    file is confined to the folder and checked against its size and checksum as it is read.

    ``max_brackets`` (default :data:`MAX_BRACKETS`) bounds each stream's brackets or frames."""

    def __init__(self, path: str | Path, *, max_brackets: int = MAX_BRACKETS) -> None:
        self.path = Path(path)
        if max_brackets < 1:
            raise StationError(
                f"a bracket limit of {max_brackets} (--max-brackets, or max_brackets= in a replay:// URI) "
                "is not at least 1"
            )
        if not self.path.is_dir():
            raise FixtureError(f"fixture folder {self.path} does not exist")
        self.root = self.path.resolve()  # the folder itself may be reached through a link
        self.manifest_path = self.path / MANIFEST
        try:
            size = size_inside(self.root, MANIFEST)
        except Refused as exc:
            if exc.missing:
                raise FixtureError(f"fixture {self.path} has no {MANIFEST}") from None
            raise FixtureError(f"fixture {self.path}: {MANIFEST} {exc.reason}") from None
        limit = max_brackets * MANIFEST_BYTES_PER_BRACKET
        if size > limit:
            raise FixtureError(
                f"{self.manifest_path} is over {limit} bytes ({MANIFEST_BYTES_PER_BRACKET} per allowed "
                f"bracket); pass a larger --max-brackets to read it"
            )
        manifest = load_versioned(self.manifest_path, FORMAT, VERSION, "fixture manifest", FixtureError)
        self.streams, self.files = check_manifest(manifest, str(self.manifest_path), max_brackets)

    def stream_names(self, kind: str) -> list[str]:
        return [name for name, s in self.streams.items() if s["kind"] == kind]

    def pick_stream(self, kind: str, name: str | None) -> str:
        """The stream called ``name``, or the only stream of ``kind`` (``name`` may be the kind
        itself: ``?stream=lighting`` picks a fixture's one lighting stream)."""
        names = self.stream_names(kind)
        if name == kind and name not in names:
            name = None
        if name is not None:
            if name not in names:
                raise StationError(
                    f"fixture {self.path} has no {kind} stream {name!r}; it has {names or 'none'}"
                )
            return name
        if not names:
            raise StationError(f"fixture {self.path} holds no {kind} stream")
        if len(names) > 1:
            raise StationError(f"fixture {self.path} has {kind} streams {names}; pick one with ?stream=NAME")
        return names[0]

    def verified(self, relative: str) -> Path:
        """The path of a listed file, once its size and checksum match the manifest."""
        expected = self.files.get(relative)
        if expected is None:
            raise FixtureError(f"fixture file {relative!r} is not listed in {self.manifest_path}")
        path = self.path / relative
        try:
            size, digest = digest_inside(self.root, relative, expected["bytes"] + 1)
        except Refused as exc:
            raise FixtureError(f"fixture file {path} {exc.reason}") from None
        if size != expected["bytes"]:
            raise FixtureError(
                f"fixture file {path} is truncated or altered (it is not the {expected['bytes']} bytes "
                "its manifest lists)"
            )
        if digest != expected["sha256"]:
            raise FixtureError(f"fixture file {path} is corrupt (its checksum does not match the manifest)")
        return self.root / relative

    def read(self, relative: str, dtype: type | None = None) -> np.ndarray:
        """An image of the fixture, verified against its recorded size and checksum."""
        path = self.verified(relative)
        try:
            return read_image(path, dtype)
        except StationError as exc:
            raise FixtureError(str(exc)) from None

    def calibration(self) -> Calibration | None:
        """The fixture's checked ``calib.json``, or None when the recording kept none."""
        if CALIBRATION_FILE in self.files:
            return Calibration.load(self.verified(CALIBRATION_FILE))
        if os.path.lexists(self.root / CALIBRATION_FILE):  # the name itself, never a link's target
            raise FixtureError(
                f"fixture {self.path} holds a {CALIBRATION_FILE} its manifest does not checksum (it was "
                f"recorded before calibrations were checked); re-record it with `station record`, "
                f"or delete its {CALIBRATION_FILE} to replay it without a calibration"
            )
        return None

    def bracket(self, stream: str, index: int) -> Bracket:
        records = self._field(stream, "brackets")[index]
        frames = []
        for record in records:
            pixels = self.read(record["file"])
            frames.append(
                Frame(
                    pixels=pixels,
                    bit_depth=int(record["bit_depth"]),
                    exposure_s=float(record["exposure_s"]),
                    gain=float(record["gain"]),
                    timestamp_s=float(record["timestamp_s"]),
                    sequence=int(record["sequence"]),
                    source_id=str(record["source_id"]),
                )
            )
        return Bracket.of(frames)

    def subject_frame(self, stream: str, index: int) -> SubjectFrame:
        record = self._field(stream, "frames")[index]
        return SubjectFrame(
            depth_m=self.read(record["depth"], np.float32)[..., 0],
            texture_rgb=self.read(record["texture"], np.float32),
            mask=self.read(record["mask"])[..., 0] > 127,
            intrinsics=Intrinsics.from_dict(self.streams[stream]["intrinsics"]),
            timestamp_s=float(record["timestamp_s"]),
            sequence=int(record["sequence"]),
            source_id=str(record["source_id"]),
        )

    def lighting_message(self, stream: str, index: int) -> list[bytes]:
        """The frames of a recorded lighting message, byte for byte as received. The file's
        listed size is at most :data:`~station.core.lighting_message.MAX_MESSAGE_BYTES` (checked
        when the fixture opened), and no more than that is read, whatever the file on disk holds."""
        record = self._field(stream, "messages")[index]
        relative = record["file"]
        path = self.verified(relative)
        expected = self.files[relative]
        with open(path, "rb") as file:
            data = file.read(expected["bytes"] + 1)
        if len(data) != expected["bytes"] or hashlib.sha256(data).hexdigest() != expected["sha256"]:
            raise FixtureError(f"fixture file {self.path / relative} changed while it was read")
        frames, start = [], 0
        for size in record["frame_bytes"]:
            frames.append(data[start : start + size])
            start += size
        return frames

    def count(self, stream: str) -> int:
        return len(self._field(stream, RECORDS[self.streams[stream]["kind"]]))

    def timestamps(self, stream: str) -> list[float]:
        """The first timestamp of each bracket, frame or message, for pacing a replay."""
        kind = self.streams[stream]["kind"]
        records = self._field(stream, RECORDS[kind])
        return [float((r[0] if kind == "camera" else r)["timestamp_s"]) for r in records]

    def _field(self, stream: str, key: str) -> list:
        return self.streams[stream][key]
