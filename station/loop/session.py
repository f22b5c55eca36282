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

import time
from collections.abc import Callable
from contextlib import ExitStack, closing

from station.core.calibration import Calibration
from station.core.errors import StationError
from station.drivers.camera import Camera
from station.drivers.sources import open_camera
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.results import RunResult
from station.loop.settings import Settings
from station.loop.signals import stop_on_signals
from station.loop.sites.lighting_sources import open_lighting
from station.loop.sites.remote_worker import MessageSource
from station.loop.subjects import open_subject
from station.loop.telemetry import Telemetry
from station.walls import open_wall

__all__ = ["open_probe", "run_session"]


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
    if not (run.camera or run.lighting) or not run.subject:
        raise StationError(
            "station run needs --camera URI (or Site A's --lighting tcp://HOST:PORT) and --subject URI "
            "(or [run] camera/lighting/subject in --config)"
        )
    if not run.wall:
        raise StationError("station run needs at least one --wall, such as files:out/frames or null:")
    started_at = time.perf_counter()
    with ExitStack() as stack:
        lighting: Camera | MessageSource
        if run.lighting:
            lighting, calibration = stack.enter_context(open_lighting(run.lighting, settings.sites)), None
        else:
            lighting, calibration = open_probe(stack, run.camera or "", run.calib)
        subject = stack.enter_context(open_subject(run.subject))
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
            lighting, subject, walls, pipeline, run, telemetry, startup=startup, started_at=started_at
        )
        with stop_on_signals(loop.stop):
            return loop.run()


def open_probe(stack: ExitStack, uri: str, calib: str | None) -> tuple[Camera, Calibration]:
    """The probe camera at ``uri`` (closed with ``stack``) and its calibration: ``calib``, or the
    camera's own."""
    camera = stack.enter_context(open_camera(uri))
    calibration = Calibration.load(calib) if calib else camera.factory_calibration()
    if calibration is None:
        raise StationError(f"{uri} has no calibration of its own; pass --calib calib.json")
    if camera.live and calibration.latency_frames is not None:
        camera.exposure_latency = calibration.latency_frames  # what the step test measured
    return camera, calibration
