"""One run of the live loop from its settings: open the camera, the subject and the walls,
load the calibration, build the pipeline, run until done, and close everything.

Start-up is timed step by step from here (``open``: camera, subject, calibration and walls;
``tables`` and ``stages``: the pipeline, :attr:`~station.loop.pipeline.Pipeline.build_s`), and
the loop adds the first lighting and the first frame (:mod:`station.loop.results`).

Ctrl-C and SIGTERM end the run cleanly, outputs flushed and finalised, and the result says
which (``stopped_by``: the CLI exits 130 for Ctrl-C and 0 for SIGTERM); a second Ctrl-C
raises KeyboardInterrupt at once, for a shutdown that hangs. Before the loop runs (imports,
opening, the pipeline's builds) :mod:`station.entry` handles them, with the same exit codes.
"""

from __future__ import annotations

import signal
import threading
import time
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
    on_url: Callable[[str], None] | None = None,
    telemetry_path: str | None = None,
) -> RunResult:
    """Run the loop that ``settings.run`` describes; ``on_status`` gets the once-a-second line,
    ``on_url`` the address of each wall that has one (the web wall) once it listens."""
    run = settings.run
    if not run.camera or not run.subject:
        raise StationError(
            "station run needs --camera URI and --subject URI (or [run] camera/subject in --config)"
        )
    if not run.wall:
        raise StationError("station run needs at least one --wall, such as files:out/frames or null:")
    started_at = time.perf_counter()
    with ExitStack() as stack:
        camera = stack.enter_context(open_camera(run.camera))
        subject = stack.enter_context(open_subject(run.subject))
        calibration = Calibration.load(run.calib) if run.calib else camera.factory_calibration()
        if calibration is None:
            raise StationError(f"{run.camera} has no calibration of its own; pass --calib calib.json")
        if camera.live and calibration.latency_frames is not None:
            camera.exposure_latency = calibration.latency_frames  # what the step test measured
        opened = time.perf_counter()
        pipeline = Pipeline(calibration, settings)
        built = time.perf_counter()
        walls = []
        for text in run.wall:  # the loop's wall threads close them; these callbacks cover a failed start
            walls.append(open_wall(text))
            stack.callback(walls[-1].close)
        for wall in walls:
            address = getattr(wall, "url", None)
            if on_url is not None and isinstance(address, str):
                on_url(address)
        telemetry = stack.enter_context(closing(Telemetry(telemetry_path, on_status=on_status)))
        startup = {"open": (opened - started_at) + (time.perf_counter() - built), **pipeline.build_s}
        loop = LiveLoop(
            camera, subject, walls, pipeline, run, telemetry, startup=startup, started_at=started_at
        )
        with _stop_on_signals(loop):
            return loop.run()


@contextmanager
def _stop_on_signals(loop: LiveLoop) -> Iterator[None]:
    """Ctrl-C and SIGTERM stop the loop cleanly (in the main thread only, where signals land)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum: int, frame: FrameType | None) -> None:
        loop.stop("terminate")

    def interrupt(signum: int, frame: FrameType | None) -> None:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # a second Ctrl-C: out at once
        loop.stop("interrupt")

    previous = {
        number: signal.signal(number, handler)
        for number, handler in ((signal.SIGTERM, terminate), (signal.SIGINT, interrupt))
    }
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
