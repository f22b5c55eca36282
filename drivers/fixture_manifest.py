"""What a fixture manifest must hold before any of its images is read, and its stated limits.

A manifest comes from a file anyone may have written, so :func:`check_manifest` checks all
of it once, where it enters, and every later use may trust it: the tables have the right
types; every file name stays inside the fixture (:func:`~.confined.name_problem`) and every
file a record or a truth names is listed with its size and SHA-256; the numbers are finite
(JSON's ``Infinity``, ``NaN`` and ``1e400`` parse as floats), with exposures within
:data:`~station.core.frames.EXPOSURE_RANGE_S`, positive gains, non-negative timestamps that
never go back in time, and bit depths of 1 to 16; every stream's ``truth`` is an object whose
images are listed; the counts are within :data:`MAX_BRACKETS`, :data:`MAX_EXPOSURES` and
:data:`MAX_MESSAGE_FRAMES`; and a recorded lighting message's frame sizes add up to its file's
listed size, at most :data:`~station.core.lighting_message.MAX_MESSAGE_BYTES`.
Each refusal is one sentence naming the manifest, the stream and the record.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from station.core.errors import FixtureError, StationError
from station.core.frames import EXPOSURE_RANGE_S, Intrinsics, is_whole
from station.core.lighting_message import MAX_MESSAGE_BYTES
from station.drivers.confined import name_problem

__all__ = [
    "MANIFEST_BYTES_PER_BRACKET",
    "MAX_BRACKETS",
    "MAX_EXPOSURES",
    "MAX_MESSAGE_FRAMES",
    "RECORDS",
    "check_manifest",
]

RECORDS = {"camera": "brackets", "subject": "frames", "lighting": "messages"}
"""The list each kind of stream keeps its records in: brackets of frames, subject frames, or
received lighting messages."""

MAX_BRACKETS = 10_000
"""Most brackets of a camera stream, or frames of a subject stream, one manifest may list,
checked before any image is read. A replay reads one bracket at a time, so this bounds the
time a replay takes and the manifest's own size, not the frames' memory. Raise it with
``station replay --max-brackets N`` or ``replay://DIR?max_brackets=N``."""

MAX_EXPOSURES = 64
"""Most frames in one bracket (a bracket is held whole while it is merged); not overridable."""

MAX_MESSAGE_FRAMES = 64
"""Most frames in one recorded lighting message (a lighting message has at most 10: its header
and nine arrays); this bounds a message's record in the manifest."""

MANIFEST_BYTES_PER_BRACKET = 512 * MAX_EXPOSURES
"""A manifest may hold this many bytes per allowed bracket, checked from its size before it is
parsed: 512 bytes for each of a bracket's :data:`MAX_EXPOSURES` frames (a recorded frame
takes about 370 bytes, its record and its files entry), so a recorded manifest within the count
limits is not refused by its size; 32 kB a bracket, 330 MB at :data:`MAX_BRACKETS`."""


def _number(value: object) -> float | None:
    """``value`` as a finite float, or None when it is not a finite JSON number."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except OverflowError:  # an integer too large for a float
        return None
    return number if math.isfinite(number) else None


def _within(low: float, high: float = math.inf, *, above: bool = False) -> Callable[[object], bool]:
    """A check that a value is a finite number from ``low`` (or above it) to ``high``."""

    def valid(value: object) -> bool:
        number = _number(value)
        return number is not None and (number > low if above else number >= low) and number <= high

    return valid


def _bit_depth(value: object) -> bool:
    return is_whole(value) and 1 <= int(value) <= 16


def _frame_sizes(value: object) -> bool:
    return (
        isinstance(value, list)
        and 1 <= len(value) <= MAX_MESSAGE_FRAMES
        and all(is_whole(size) and size >= 0 for size in value)
    )


_Check = tuple[Callable[[object], bool], str]
_TEXT: _Check = (lambda v: isinstance(v, str), "text")
_FILE: _Check = (lambda v: isinstance(v, str), "a file name")
_TIME: _Check = (_within(0.0), "a finite number of seconds, not negative")
_EXPOSURE: _Check = (
    _within(*EXPOSURE_RANGE_S),
    "a number of seconds from {:g} to {:g}".format(*EXPOSURE_RANGE_S),
)
_FIELDS: dict[str, dict[str, _Check]] = {
    "camera": {
        "file": _FILE,
        "exposure_s": _EXPOSURE,
        "gain": (_within(0.0, above=True), "a finite number above 0"),
        "timestamp_s": _TIME,
        "sequence": (is_whole, "a whole number"),
        "bit_depth": (_bit_depth, "a whole number from 1 to 16"),
        "source_id": _TEXT,
    },
    "subject": {
        "depth": _FILE,
        "texture": _FILE,
        "mask": _FILE,
        "timestamp_s": _TIME,
        "sequence": (is_whole, "a whole number"),
        "source_id": _TEXT,
    },
    "lighting": {
        "file": _FILE,
        "frame_bytes": (_frame_sizes, f"a list of 1 to {MAX_MESSAGE_FRAMES} whole numbers of bytes"),
        "timestamp_s": _TIME,
    },
}
"""The fields every record carries, by stream kind, with what each must be."""

_FILE_FIELDS = {"file", "depth", "texture", "mask", "truth_normals"}
_TRUTH_FILES = ("radiance", "ball_mask")


def check_manifest(data: dict[str, Any], where: str, max_brackets: int) -> tuple[dict, dict]:
    """The ``(streams, files)`` tables of a loaded manifest, once every rule above holds."""
    streams, files = data.get("streams"), data.get("files")
    if not isinstance(streams, dict) or not isinstance(files, dict):
        raise FixtureError(f"{where} lacks its streams or files table")
    for name, entry in files.items():
        problem = name_problem(name)
        if problem is not None:
            raise FixtureError(f"{where}: file entry {name!r} {problem}")
        if not (
            isinstance(entry, dict)
            and is_whole(entry.get("bytes"))
            and entry["bytes"] >= 0
            and _is_sha256(entry.get("sha256"))
        ):
            raise FixtureError(f"{where}: file entry {name!r} needs a whole 'bytes' and a hex 'sha256'")
    for name, stream in streams.items():
        _check_stream(f"{where}: stream {name!r}", stream, files, max_brackets)
    return streams, files


def _is_sha256(value: object) -> bool:
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def _check_stream(where: str, stream: object, files: dict, max_brackets: int) -> None:
    """Refuse a stream whose records lack a field, hold a bad value or name an unlisted file."""
    kind = stream.get("kind") if isinstance(stream, dict) else None
    if not isinstance(stream, dict) or kind not in _FIELDS:
        raise FixtureError(f"{where} has unknown kind {kind!r}")
    key = RECORDS[kind]
    records = stream.get(key)
    if not isinstance(records, list):
        raise FixtureError(f"{where} has no {key!r} list")
    if len(records) > max_brackets:
        raise FixtureError(
            f"{where} lists {len(records)} {key}, over the limit of {max_brackets}; to read it, pass station "
            f"replay --max-brackets {len(records)} (or max_brackets={len(records)} in a replay:// URI)"
        )
    if not isinstance(stream.get("uri", ""), str):
        raise FixtureError(f"{where} has a 'uri' that is not text")
    _check_truth(where, stream.get("truth", {}), files)
    if kind == "camera":
        _check_brackets(where, records)
    elif kind == "subject" and records:
        try:
            Intrinsics.from_dict(stream.get("intrinsics"))  # type: ignore[arg-type]
        except StationError as exc:
            raise FixtureError(f"{where}: {exc}") from None
    flat = [frame for bracket in records for frame in bracket] if kind == "camera" else records
    for index, record in enumerate(flat):
        _check_record(where, index, record, _FIELDS[kind], files)
    if kind == "lighting":
        _check_messages(where, records, files)
    # Pacing follows the first timestamp of each bracket or frame (Fixture.timestamps).
    starts = [(bracket[0] if kind == "camera" else bracket)["timestamp_s"] for bracket in records]
    for index in range(1, len(starts)):
        if starts[index] < starts[index - 1]:
            raise FixtureError(f"{where}: {key[:-1]} {index} goes back in time (its timestamp_s is earlier)")


def _check_brackets(where: str, brackets: list) -> None:
    for index, bracket in enumerate(brackets):
        if not isinstance(bracket, list) or not bracket:
            raise FixtureError(f"{where}: every bracket must be a non-empty list of frames")
        if len(bracket) > MAX_EXPOSURES:
            raise FixtureError(
                f"{where}: bracket {index} holds {len(bracket)} frames, over the limit of {MAX_EXPOSURES}"
            )


def _check_messages(where: str, messages: list, files: dict) -> None:
    """A recorded message's file holds exactly its frames, and no more than a subscriber takes."""
    for index, message in enumerate(messages):
        listed = files[message["file"]]["bytes"]
        if sum(message["frame_bytes"]) != listed:
            raise FixtureError(
                f"{where}: message {index}'s frame_bytes add up to {sum(message['frame_bytes'])}, not the "
                f"{listed} bytes listed for its file"
            )
        if listed > MAX_MESSAGE_BYTES:
            raise FixtureError(
                f"{where}: message {index} is {listed} bytes, over the {MAX_MESSAGE_BYTES} a lighting "
                "message may hold"
            )


def _check_truth(where: str, truth: object, files: dict) -> None:
    """A stream's ``truth`` is an object and the images it names are listed. Only a camera's
    holds any (radiance, ball mask, response); a subject's truth is per frame (``truth_normals``)."""
    if not isinstance(truth, dict):
        raise FixtureError(f"{where} has a 'truth' that is not an object")
    for field in _TRUTH_FILES:
        if field in truth:
            _check_listed(f"{where}: truth", field, truth[field], files)


def _check_record(where: str, index: int, record: object, fields: dict[str, _Check], files: dict) -> None:
    if not isinstance(record, dict):
        raise FixtureError(f"{where}: record {index} is not an object")
    for field, (valid, meaning) in fields.items():
        if not valid(record.get(field)):
            raise FixtureError(f"{where}: record {index} lacks a valid {field!r} ({meaning})")
    for field in _FILE_FIELDS & record.keys():
        _check_listed(f"{where}: record {index}", field, record[field], files)


def _check_listed(where: str, field: str, name: object, files: dict) -> None:
    """Every file a manifest uses must be in its files table, so it is checksummed when read."""
    if not isinstance(name, str) or name not in files:
        raise FixtureError(
            f"{where}'s {field!r} {name!r} is not in the manifest's files table (every file is checksummed)"
        )
