"""What every wall output gets: relit frames, the current lighting and the live stats."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from station.core.products import Lighting

__all__ = ["Wall", "WallFrame"]


@dataclass(frozen=True)
class WallFrame:
    """One relit frame as the wall shows it.

    ``index`` counts the loop's output frames (a looping replay repeats its recorded
    sequence numbers, which ``subject_sequence`` keeps). ``captured_s`` is the
    ``time.perf_counter()`` at which the subject frame arrived, for end-to-end latency.
    """

    index: int
    linear_rgb: np.ndarray | None
    """None unless a wall of the loop asks for it (:attr:`Wall.wants_linear`): on the device
    path the linear frame is made and downloaded only then."""
    srgb8: np.ndarray
    mask: np.ndarray
    subject_sequence: int
    captured_s: float


class Wall(ABC):
    """A sink for relit frames. The loop calls ``show`` from one thread of the wall's own,
    so a slow wall (files, video) never holds up the others or the shading."""

    name: str = "wall"
    queue_size: int = 2
    """Frames that may wait for this wall."""
    records_every_frame: bool = False
    """True for a recording (files, video): the loop waits for room in its queue rather than
    drop a frame, so the recording is complete and the loop runs no faster than it writes."""
    wants_linear: bool = False
    """True for a wall that shows the linear frame (an EXR recording), not the 8-bit one alone."""

    @abstractmethod
    def show(self, frame: WallFrame) -> None:
        """Put one frame on the wall."""

    def lighting(self, lighting: Lighting) -> None:  # noqa: B027 - most walls show frames only
        """A new lighting was published (the probe, its lights, the environment faces)."""

    def stats(self, stats: dict) -> None:  # noqa: B027 - most walls show frames only
        """The loop's once-a-second telemetry record."""

    def close(self) -> None:  # noqa: B027 - most walls hold nothing to release
        """Flush and finish the output: after it the files are complete and playable."""
