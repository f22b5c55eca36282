"""Small fixtures for the replay tests of issue 16: a real recording from the fakes (with a
``calib.json``), the edits an attacker or an unlucky user makes to its manifest, and a
synthetic fixture of many brackets that all name one image."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from station.core.imageio import write_image
from station.loop.recording import record

TINY_CAMERA = "fake://mirrorball?width=48&height=48&env_height=32&supersample=1"
TINY_SUBJECT = "fake://subject?width=40&height=40"


def recorded(folder: Path) -> Path:
    """A fixture of 2 brackets of 2 exposures and 2 subject frames, with truth and calib.json."""
    return record([TINY_CAMERA, TINY_SUBJECT], 2, folder, brackets=2, exposures_s=[1 / 1000, 1 / 60])


def edit_manifest(folder: Path, change: Callable[[dict], object], indent: int | None = None) -> None:
    """Load ``folder``'s manifest, let ``change`` edit it in place, and write it back (with
    ``indent=1`` laid out as the recorder writes it)."""
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest, indent=indent))


def first_frame(manifest: dict) -> dict:
    """The record of the first frame of the first camera bracket."""
    return manifest["streams"]["camera0"]["brackets"][0][0]


def listing(path: Path) -> dict:
    """A manifest files-table entry for the file at ``path``."""
    data = path.read_bytes()
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def synthetic(folder: Path, brackets: int, exposures: int = 1, size: int = 8) -> Path:
    """A fixture whose ``brackets`` camera brackets of ``exposures`` frames all name one
    ``size``×``size`` PNG of noise: a long recording that costs almost no disk. A bracket's
    exposures fall by a quarter stop each, from 1/32 s, so even 64 stay within
    :data:`~station.core.frames.EXPOSURE_RANGE_S`."""
    (folder / "camera0").mkdir(parents=True)
    rng = np.random.default_rng(0)
    write_image(folder / "camera0" / "frame.png", rng.integers(0, 256, (size, size, 3), dtype=np.uint8))
    record_of = {"file": "camera0/frame.png", "gain": 1.0, "bit_depth": 8, "source_id": "synthetic"}
    stream = [
        [
            {
                **record_of,
                "exposure_s": 2.0 ** -(5 + k / 4),
                "timestamp_s": 1.0 + i + k / 100,
                "sequence": i * exposures + k,
            }
            for k in range(exposures)
        ]
        for i in range(brackets)
    ]
    manifest = {
        "format": "station-fixture",
        "version": 1,
        "streams": {"camera0": {"kind": "camera", "uri": "synthetic", "brackets": stream}},
        "files": {"camera0/frame.png": listing(folder / "camera0" / "frame.png")},
    }
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


class FakeClock:
    """``time.monotonic`` and ``time.sleep`` for a paced replay: a sleep moves the clock on at
    once, and each one is kept in ``slept``."""

    def __init__(self, monkeypatch) -> None:
        self.now = 0.0
        self.slept: list[float] = []
        monkeypatch.setattr(time, "monotonic", lambda: self.now)
        monkeypatch.setattr(time, "sleep", self.sleep)

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds
