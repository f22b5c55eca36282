"""The camera calibration file, ``calib.json``: inverse response tables and mirror-ball geometry.

Format (``format`` "station-calibration", ``version`` 1)::

    {"format": ..., "version": 1, "source": "how it was made",
     "response": {"bit_depth": 10, "inverse": [[x_r, x_g, x_b], ...]},   # one row per code
     "ball": {"centre_m": [x, y, z], "radius_m": R},                      # camera frame
     "intrinsics": {"fx": ..., "fy": ..., "cx": ..., "cy": ..., "width": ..., "height": ...}}

``inverse[code]`` is the exposure (radiance × seconds, in relative radiance units) that
produced ``code``, per channel; radiance follows by dividing by exposure time and gain.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from station.errors import StationError
from station.frames import Intrinsics
from station.imageio import atomic_path
from station.mirrorball import BallGeometry

__all__ = ["FORMAT", "VERSION", "Calibration", "InverseResponse"]

FORMAT = "station-calibration"
VERSION = 1


@dataclass(frozen=True)
class InverseResponse:
    """Exposure (radiance × seconds) per code of a ``bit_depth``-bit camera and channel: (2**bits, 3)."""

    bit_depth: int
    table: np.ndarray

    def __post_init__(self) -> None:
        if self.table.shape != (1 << self.bit_depth, 3):
            raise StationError(
                f"an inverse response for {self.bit_depth}-bit codes needs {1 << self.bit_depth}×3 "
                f"entries, not {self.table.shape}"
            )
        if not np.all(np.isfinite(self.table)) or np.any(self.table < 0):
            raise StationError("inverse response entries must be finite and not negative")
        if np.any(np.diff(self.table, axis=0) < 0):
            raise StationError("inverse response is not monotonic in code")

    @classmethod
    def linear(cls, bit_depth: int) -> InverseResponse:
        codes = np.arange(1 << bit_depth, dtype=np.float64) / ((1 << bit_depth) - 1)
        return cls(bit_depth, np.repeat(codes[:, None], 3, axis=1))


@dataclass(frozen=True)
class Calibration:
    """Everything the lighting stages need to know about the Site A camera."""

    response: InverseResponse
    ball: BallGeometry
    intrinsics: Intrinsics
    source: str = ""

    def save(self, path: str | Path) -> None:
        data = {
            "format": FORMAT,
            "version": VERSION,
            "source": self.source,
            "response": {"bit_depth": self.response.bit_depth, "inverse": self.response.table.tolist()},
            "ball": self.ball.to_dict(),
            "intrinsics": self.intrinsics.to_dict(),
        }
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        path = Path(path)
        if not path.is_file():
            raise StationError(f"calibration file {path} does not exist")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise StationError(f"calibration file {path} is not valid JSON") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise StationError(f"{path} is not a station calibration file")
        if data.get("version") != VERSION:
            raise StationError(f"{path} has version {data.get('version')!r}; this station reads {VERSION}")
        try:
            response = InverseResponse(
                int(data["response"]["bit_depth"]), np.asarray(data["response"]["inverse"], dtype=np.float64)
            )
            return cls(
                response=response,
                ball=BallGeometry.from_dict(data["ball"]),
                intrinsics=Intrinsics.from_dict(data["intrinsics"]),
                source=str(data.get("source", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StationError(f"calibration file {path} is missing or has a bad field ({exc})") from None
