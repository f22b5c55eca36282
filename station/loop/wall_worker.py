"""One wall behind its own bounded queue and thread, so a slow wall (files, video) never holds
up the others or the shading; the thread closes the wall when its queue is done.

A recording wall may be limited to the run's first frames (``record_frames``): the demo
records the fixture's first pass to files and keeps looping for a warm speed figure, which
the files wall would otherwise hold to its writing speed."""

from __future__ import annotations

import threading
import time

from station.core.errors import StationError
from station.core.timing import StageTimes
from station.loop.queues import Closed, DropOldestQueue
from station.loop.telemetry import Telemetry
from station.walls import Wall, WallFrame

__all__ = ["WallWorker"]


class WallWorker:
    """Shows the frames put in :attr:`queue` on one wall; a frame the wall refuses is a warning,
    anything else (a write that failed: :class:`~station.core.atomic.WriteError`, or a bug)
    ends this wall, lands in ``errors`` and sets ``stop``, which ends the run."""

    def __init__(
        self,
        wall: Wall,
        telemetry: Telemetry,
        times: StageTimes,
        errors: list[BaseException],
        stop: threading.Event,
        record_frames: int | None = None,
    ) -> None:
        self.wall = wall
        self.stop = stop
        self.limit = record_frames if wall.records_every_frame else None
        self.times = times
        self.stage = f"show {wall.name.split(':')[0]}"
        self.queue: DropOldestQueue[WallFrame] = DropOldestQueue(wall.queue_size)
        self.telemetry = telemetry
        self.errors = errors
        self.shown = 0
        self.finished = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"wall {wall.name}", daemon=True)

    def put(self, frame: WallFrame) -> None:
        """Hand a frame over: a recording waits for room (even when stopping: it was shaded);
        a live wall drops its oldest waiting frame. A recording past its ``record_frames``
        takes no more."""
        if self.limit is not None and frame.index >= self.limit:
            return
        if self.wall.records_every_frame:
            self.queue.put_wait(frame, self.finished)
        else:
            self.queue.put(frame)

    def _run(self) -> None:
        try:
            while True:
                try:
                    frame = self.queue.take()
                except Closed:
                    return
                self._show(frame)
        except BaseException as error:  # a failed write or a bug: stop the run, the caller raises it
            self._fail(error)
        finally:
            self.finished.set()
            try:
                self.wall.close()
            except BaseException as error:
                self._fail(error)

    def _fail(self, error: BaseException) -> None:
        self.errors.append(error)
        self.stop.set()

    def _show(self, frame: WallFrame) -> None:
        try:
            self.times.run(self.stage, lambda: self.wall.show(frame))
        except StationError as error:
            self.telemetry.warn(f"{self.wall.name} could not show a frame: {error}", key=self.wall.name)
            return
        self.shown += 1
        self.telemetry.resolve(self.wall.name, f"{self.wall.name} shows frames again")
        if frame.index > 0:  # the first frame's latency holds the OpenCL builds: start-up, not warm
            self.telemetry.frame_shown((time.perf_counter() - frame.captured_s) * 1e3)
