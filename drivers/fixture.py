"""The fixture format: recorded brackets and subject frames, with the fakes' ground truth.

A fixture is a folder holding ``manifest.json`` and image files:

- codes as 8- or 16-bit PNG (the raw code values, whatever the sensor's bit depth);
- depth, texture and radiance as float32 EXR (NaN kept as NaN), true normals as half EXR;
- masks as 8-bit PNG (0 or 255).

The manifest (``format`` "station-fixture", ``version`` 1) lists the streams in
recording order. A camera stream holds brackets of frame records (file, exposure_s,
gain, timestamp_s, sequence, bit_depth, source_id); a subject stream holds frame
records (depth, texture, mask, timestamp_s, sequence, and truth_normals when the
source knew them) and the intrinsics. Each stream may carry a ``truth`` object.
Every file's size and SHA-256 are listed, so a truncated or altered file is caught
by name. The writer fills a hidden sibling folder and renames it into place, so a
failed recording leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from station.core.calibration import Calibration
from station.core.errors import FixtureError, StationError
from station.core.formats import load_versioned, save_versioned
from station.core.frames import Bracket, Frame, Intrinsics, SubjectFrame
from station.core.imageio import read_image, write_image

__all__ = ["CALIBRATION_FILE", "FORMAT", "VERSION", "Fixture", "FixtureWriter"]

FORMAT = "station-fixture"
VERSION = 1
MANIFEST = "manifest.json"
CALIBRATION_FILE = "calib.json"
"""A camera calibration recorded beside the streams (for fakes, their ground truth)."""


_NUMBER = (int, float)
_RECORD_FIELDS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "camera": {
        "file": str,
        "exposure_s": _NUMBER,
        "gain": _NUMBER,
        "timestamp_s": _NUMBER,
        "sequence": int,
        "bit_depth": int,
        "source_id": str,
    },
    "subject": {
        "depth": str,
        "texture": str,
        "mask": str,
        "timestamp_s": _NUMBER,
        "sequence": int,
        "source_id": str,
    },
}
"""The fields every frame record carries, by stream kind."""


class FixtureWriter:
    """Builds a fixture folder; use as a context manager, then it appears at ``path`` complete."""

    def __init__(self, path: str | Path, *, overwrite: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise StationError(f"{self.path} already exists; choose a new folder or pass --overwrite")
        self.overwrite = overwrite
        self.streams: dict[str, dict[str, Any]] = {}
        self.files: dict[str, dict[str, Any]] = {}

    def __enter__(self) -> FixtureWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.work = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        self.work.chmod(0o755)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            shutil.rmtree(self.work, ignore_errors=True)
            return
        save_versioned(
            self.work / MANIFEST, FORMAT, VERSION, {"streams": self.streams, "files": self.files}, indent=1
        )
        if self.path.exists() and self.overwrite:
            shutil.rmtree(self.path)
        self.work.rename(self.path)

    def _write(self, relative: str, pixels: np.ndarray) -> str:
        target = self.work / relative
        target.parent.mkdir(mode=0o755, exist_ok=True)
        write_image(target, pixels)
        data = target.read_bytes()
        self.files[relative] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        return relative

    def add_stream(self, name: str, kind: str, uri: str, **info: Any) -> None:
        if name in self.streams:
            raise StationError(f"stream {name!r} is recorded twice")
        entry: dict[str, Any] = {"kind": kind, "uri": uri, **info}
        entry["brackets" if kind == "camera" else "frames"] = []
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

    def add_calibration(self, calibration: Calibration) -> None:
        calibration.save(self.work / CALIBRATION_FILE)

    def add_truth_image(self, stream: str, name: str, pixels: np.ndarray) -> str:
        """Store a ground-truth image for ``stream`` and return its path in the fixture."""
        suffix = ".exr" if pixels.dtype.kind == "f" else ".png"
        return self._write(f"truth/{stream}_{name}{suffix}", pixels)


class Fixture:
    """A fixture folder opened for reading; every file is checked against the manifest as it is read."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        manifest_path = self.path / MANIFEST
        if not self.path.is_dir():
            raise FixtureError(f"fixture folder {self.path} does not exist")
        if not manifest_path.is_file():
            raise FixtureError(f"fixture {self.path} has no {MANIFEST}")
        manifest = load_versioned(manifest_path, FORMAT, VERSION, "fixture manifest", FixtureError)
        try:
            self.streams: dict[str, dict[str, Any]] = dict(manifest["streams"])
            self.files: dict[str, dict[str, Any]] = dict(manifest["files"])
        except (KeyError, TypeError, ValueError):
            raise FixtureError(f"{manifest_path} lacks its streams or files table") from None
        self.manifest_path = manifest_path
        for name, stream in self.streams.items():
            self._check_stream(name, stream)

    def _check_stream(self, name: str, stream: Any) -> None:
        """Refuse a manifest whose records lack a field or hold the wrong type, naming the record."""
        where = f"{self.manifest_path}: stream {name!r}"
        kind = stream.get("kind") if isinstance(stream, dict) else None
        if kind not in _RECORD_FIELDS:
            raise FixtureError(f"{where} has unknown kind {kind!r}")
        key = "brackets" if kind == "camera" else "frames"
        records = stream.get(key)
        if not isinstance(records, list):
            raise FixtureError(f"{where} has no {key!r} list")
        if kind == "subject":
            if records:
                Intrinsics.from_dict(stream.get("intrinsics", {}))
        else:
            if not all(isinstance(b, list) and b for b in records):
                raise FixtureError(f"{where}: every bracket must be a non-empty list of frames")
            records = [frame for bracket in records for frame in bracket]
        for index, record in enumerate(records):
            for field, kinds in _RECORD_FIELDS[kind].items():
                value = record.get(field) if isinstance(record, dict) else None
                if not isinstance(value, kinds) or isinstance(value, bool):
                    raise FixtureError(f"{where}: record {index} lacks a valid {field!r}")

    def stream_names(self, kind: str) -> list[str]:
        return [name for name, s in self.streams.items() if s.get("kind") == kind]

    def pick_stream(self, kind: str, name: str | None) -> str:
        """The stream called ``name``, or the only stream of ``kind``."""
        names = self.stream_names(kind)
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

    def read(self, relative: str, dtype: type | None = None) -> np.ndarray:
        """An image of the fixture, verified against its recorded size and checksum."""
        path = self.path / relative
        expected = self.files.get(relative)
        if expected is None:
            raise FixtureError(f"fixture file {path} is not listed in {self.manifest_path}")
        if not path.is_file():
            raise FixtureError(f"fixture file {path} is missing")
        data = path.read_bytes()
        if len(data) != expected["bytes"]:
            raise FixtureError(
                f"fixture file {path} is truncated or altered "
                f"({len(data)} bytes, expected {expected['bytes']})"
            )
        if hashlib.sha256(data).hexdigest() != expected["sha256"]:
            raise FixtureError(f"fixture file {path} is corrupt (its checksum does not match the manifest)")
        try:
            return read_image(path, dtype)
        except StationError as exc:
            raise FixtureError(str(exc)) from None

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

    def count(self, stream: str) -> int:
        return len(self._field(stream, "brackets" if self.streams[stream]["kind"] == "camera" else "frames"))

    def timestamps(self, stream: str) -> list[float]:
        """The first timestamp of each bracket or frame, for pacing a replay."""
        if self.streams[stream]["kind"] == "camera":
            return [float(b[0]["timestamp_s"]) for b in self._field(stream, "brackets")]
        return [float(f["timestamp_s"]) for f in self._field(stream, "frames")]

    def _field(self, stream: str, key: str) -> list:
        return self.streams[stream][key]
