"""The live loop end to end: fps and latency replaying the bundled fixture as fast as possible.

    station bench loop [--frames 600] [--repeats 3] [--soak 10000]

Each OpenCL device found is measured in a process of its own (``STATION_CL_DEVICE``). The
loop relights the fixture's 512² subject with 144 median-cut lights and the prefiltered
specular map (the fixture's calibration, a 360×180 map), lighting from its brackets once a
second, into:

- ``null:`` (frames accepted and discarded): the loop's own throughput;
- ``files:`` writing every PNG and EXR (and PNG only), in the background;
- for a peer in the same run, the spine's sequential loop: light every 30th frame, then
  read, shade, tone-map and drop each frame, one after the other in one thread (its
  latency is its frame time, which holds the bracket's work every 30th frame).

Reported: the median over repeats of the warm fps (frames after the first relit one, over the
time after it: :mod:`station.loop.results`), of p50/p99 end-to-end latency (subject frame read
to wall done) and of the loop's start-up (first lighting and first frame; the peer's is its
first frame). ``--soak N`` then runs N frames into ``null:`` and reports the resident
memory after the first 1,000 (the warm-up) and at the end.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

from station.bench.common import arguments, on_every_device, parse, print_table, verbosity_flags
from station.core.checkout import DEMO_FIXTURE
from station.core.console import progress
from station.drivers.sources import open_camera, open_subject
from station.kernels.runtime import runtime
from station.lighting.lights import LightsSettings
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.settings import RunSettings, Settings
from station.loop.telemetry import Telemetry, percentiles_ms
from station.subject.tonemap import auto_exposure, tonemap_srgb8
from station.walls import open_wall

FIXTURE = DEMO_FIXTURE
URI = f"replay://{FIXTURE}?loop=1"
SETTINGS = Settings(lights=LightsSettings(count=144))


def _pipeline(camera) -> Pipeline:
    return Pipeline(camera.factory_calibration(), SETTINGS)


Row = tuple[float, float, float, float]
"""fps, p50 ms, p99 ms, start-up s (NaN where there is none)."""


def _number(value: float | None) -> float:
    return math.nan if value is None else value


def pipelined(wall_uri: str, frames: int) -> Row:
    with open_camera(URI) as camera, open_subject(URI) as subject:
        loop = LiveLoop(
            camera,
            subject,
            [open_wall(wall_uri)],
            _pipeline(camera),
            RunSettings(frames=frames),
            Telemetry(),
        )
        result = loop.run()
    latency = result.latency_ms
    return result.fps, _number(latency["p50"]), _number(latency["p99"]), _number(result.startup_s)


def sequential(frames: int) -> Row:
    """The peer's warm fps and frame-time percentiles (its latency: a frame waits for the
    bracket work done before it in the same thread) and its first frame as start-up."""
    with open_camera(URI) as camera, open_subject(URI) as subject:
        pipeline = _pipeline(camera)
        exposure = None
        frame_ms = []
        for index in range(frames + 1):
            begin = time.perf_counter()
            if index % 30 == 0:
                lighting = pipeline.light(camera.capture_bracket())
            frame = subject.read()
            _, relit = pipeline.shade(frame, lighting)
            exposure = exposure or auto_exposure(relit.linear_rgb, relit.mask)
            tonemap_srgb8(relit.linear_rgb, exposure)
            frame_ms.append((time.perf_counter() - begin) * 1e3)
    first_ms, warm_ms = frame_ms[0], frame_ms[1:]
    latency = percentiles_ms(warm_ms)
    return frames / (sum(warm_ms) / 1e3), _number(latency["p50"]), _number(latency["p99"]), first_ms / 1e3


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def soak(frames: int) -> None:
    with open_camera(URI) as camera, open_subject(URI) as subject:
        loop = LiveLoop(
            camera, subject, [open_wall("null:")], _pipeline(camera), RunSettings(frames=frames), Telemetry()
        )
        thread = threading.Thread(target=loop.run)
        thread.start()
        warm = None
        while thread.is_alive():
            if warm is None and loop.result.frames >= 1000:
                warm = _rss_mb()
            time.sleep(0.2)
        thread.join()
    end = _rss_mb()
    if warm is None:
        print(f"soak: {loop.result.frames} frames, too few for the RSS after 1,000")
        return
    print(
        f"soak: {loop.result.frames} frames at {loop.result.fps:.1f} fps; RSS {warm:.1f} MB after 1,000 "
        f"frames, {end:.1f} MB at the end ({end - warm:+.1f} MB)"
    )


def measure(frames: int, repeats: int, soak_frames: int) -> None:
    """The table of the three walls and the peer on this process's device, then the soak."""
    with tempfile.TemporaryDirectory() as folder, progress(4 * repeats + bool(soak_frames), "loop") as bar:
        cases: dict[str, Callable[[], Row]] = {
            "null:": partial(pipelined, "null:", frames),
            "files: (PNG + EXR)": partial(pipelined, f"files:{folder}/both", frames),
            "files: (PNG only)": partial(pipelined, f"files:{folder}/png?exr=0", frames),
            "sequential (peer)": partial(sequential, frames),
        }
        rows = []
        for name, case in cases.items():
            bar.advance(0, name)
            runs = []
            for _ in range(repeats):
                runs.append(case())
                bar.step()
            fps, p50, p99, startup = (statistics.median(run[k] for run in runs) for k in range(4))
            rows.append((name, f"{fps:.1f}", f"{p50:.1f}", f"{p99:.1f}", f"{startup:.2f}"))
        print_table(
            f"{runtime().device.describe()}: median of {repeats} runs of {frames} frames, "
            "fps of the warm frames",
            ("wall", "fps", "p50 ms", "p99 ms", "start-up s"),
            rows,
        )
        if soak_frames:
            bar.advance(0, f"soak, {soak_frames} frames")
            soak(soak_frames)
            bar.step()


def main() -> None:
    parser = arguments(__doc__, repeats=3, per_device=True)
    parser.add_argument("--frames", type=int, default=600, help="frames per run")
    parser.add_argument("--soak", type=int, default=0, help="frames of the memory soak (0: none)")
    args = parse(parser)
    if args.here:
        measure(args.frames, args.repeats, args.soak)
    else:
        flags = ["--frames", str(args.frames), "--repeats", str(args.repeats), "--soak", str(args.soak)]
        on_every_device(__spec__.name, [*flags, *verbosity_flags(args)])


if __name__ == "__main__":
    main()
