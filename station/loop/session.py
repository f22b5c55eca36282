"""One run of the live loop from its settings: open the camera, the subject and the walls,
load the calibration, build the pipeline, run until done, and close everything.

SIGTERM ends the run as Ctrl-C does: outputs flushed and finalised, and the result says it
was interrupted.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import ExitStack, closing, contextmanager
from types import FrameType

from station.core.calibration import Calibration
from station.core.errors import StationError
from station.drivers.sources import open_camera, open_subject
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.results import RunResult
from station.loop.settings import Settings
from station.loop.telemetry import Telemetry
from station.walls import open_wall

__all__ = ["run_session"]


def run_session(
    settings: Settings,
    *,
    on_status: Callable[[str], None] | None = None,
    log: Callable[[str], None] | None = None,
    telemetry_path: str | None = None,
) -> RunResult:
    """Run the loop that ``settings.run`` describes; ``on_status`` gets the once-a-second line,
    ``log`` each warning and the closing lines."""
    run = settings.run
    if not run.camera or not run.subject:
        raise StationError(
            "station run needs --camera URI and --subject URI (or [run] camera/subject in --config)"
        )
    if not run.wall:
        raise StationError("station run needs at least one --wall, such as files:out/frames or null:")
    with ExitStack() as stack:
        camera = stack.enter_context(open_camera(run.camera))
        subject = stack.enter_context(open_subject(run.subject))
        calibration = Calibration.load(run.calib) if run.calib else camera.factory_calibration()
        if calibration is None:
            raise StationError(f"{run.camera} has no calibration of its own; pass --calib calib.json")
        if camera.live and calibration.latency_frames is not None:
            camera.exposure_latency = calibration.latency_frames  # what the step test measured
        pipeline = Pipeline(calibration, settings)
        walls = []
        for text in run.wall:  # the loop's wall threads close them; these callbacks cover a failed start
            walls.append(open_wall(text))
            stack.callback(walls[-1].close)
        for wall in walls:
            if hasattr(wall, "url"):
                print(f"{wall.name}: open {wall.url} in a browser", file=sys.stderr)
        telemetry = stack.enter_context(closing(Telemetry(telemetry_path, on_status=on_status, log=log)))
        loop = LiveLoop(camera, subject, walls, pipeline, run, telemetry)
        with _stop_on_sigterm(loop):
            return loop.run()


@contextmanager
def _stop_on_sigterm(loop: LiveLoop) -> Iterator[None]:
    """SIGTERM ends the loop as Ctrl-C does: outputs flushed and finalised, exit 0."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: FrameType | None) -> None:
        loop.result.interrupted = True
        loop.stop()

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
