"""The live loop end to end: fps, latency, cores and where the time goes, replaying the
bundled fixture as fast as possible.

    station bench loop [--frames 600] [--repeats 3] [--soak 10000]

Each OpenCL device found is measured in a process of its own (``STATION_CL_DEVICE``). The
loop relights the fixture's 512² subject (and the same frames upscaled to 1024²) with 144
median-cut lights and the prefiltered specular map (the fixture's calibration, a 360×180
map), lighting from its brackets once a second, into:

- ``null:`` (frames accepted and discarded): the loop's own throughput;
- ``files:`` writing every PNG and EXR (and PNG only), in the background (512² only);
- for a peer in the same run, the spine's sequential loop: light every 30th frame, then
  read, shade, tone-map and drop each frame, one after the other in one thread (its
  latency is its frame time, which holds the bracket's work every 30th frame).

Reported, as the median over repeats: the warm fps (frames after the first relit one, over
the time after it: :mod:`station.loop.results`), p50/p99 end-to-end latency (subject frame
read to wall done), the cores the process kept busy over the warm frames (its CPU seconds per
second), the shading thread's host milliseconds per frame (its own CPU time: reading,
submitting, handing over; not waiting), the device milliseconds per frame (the sum of the
chain's stages, from the queue's profile) and the start-up (first lighting and first frame;
the peer's is its first frame). A second table splits the host and device milliseconds by
stage. ``--soak N`` then runs N frames into ``null:`` and reports the resident memory after
the first 1,000 (the warm-up) and at the end.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from station.bench.common import arguments, on_every_device, parse, print_table, verbosity_flags
from station.core.checkout import DEMO_FIXTURE
from station.core.console import progress
from station.core.frames import SubjectFrame
from station.drivers.camera import DepthSource
from station.drivers.sources import open_camera, open_subject
from station.kernels.runtime import runtime
from station.kernels.subject_chain import STAGES
from station.lighting.lights import LightsSettings
from station.loop.live import LiveLoop
from station.loop.pipeline import Pipeline
from station.loop.settings import RunSettings, Settings
from station.loop.telemetry import Telemetry, percentiles_ms
from station.walls import open_wall

FIXTURE = DEMO_FIXTURE
URI = f"replay://{FIXTURE}?loop=1"
SETTINGS = Settings(lights=LightsSettings(count=144))
HOST_STAGE = "shading host"
STAGE_COLUMNS = (HOST_STAGE, *STAGES)


def _pipeline(camera) -> Pipeline:
    return Pipeline(camera.factory_calibration(), SETTINGS)


@dataclass(frozen=True)
class Row:
    """One run: NaN where there is no figure."""

    fps: float
    p50_ms: float
    p99_ms: float
    cores: float
    startup_s: float
    stage_ms: dict[str, float] = field(default_factory=dict)

    @property
    def device_ms(self) -> float:
        return sum(self.stage_ms.get(stage, 0.0) for stage in STAGES)


def _number(value: float | None) -> float:
    return math.nan if value is None else value


class Upscaled(DepthSource):
    """The fixture's subject frames, ``scale`` times larger (depth and mask nearest, texture
    bilinear, the lens scaled to match), decoded once and looped from memory."""

    paced = False

    def __init__(self, scale: int) -> None:
        with open_subject(URI) as subject:
            first = subject.read()
            frames = [first]
            while len(frames) < 16 and (frame := subject.read()).sequence != first.sequence:
                frames.append(frame)
        self.source_id = f"{first.source_id}×{scale}"
        self._frames = [_upscaled(frame, scale) for frame in frames]
        self._next = 0

    def read(self) -> SubjectFrame:
        frame = self._frames[self._next % len(self._frames)]
        self._next += 1
        return frame


def _upscaled(frame: SubjectFrame, scale: int) -> SubjectFrame:
    height, width = frame.depth_m.shape
    size = (width * scale, height * scale)
    k = frame.intrinsics
    lens = replace(
        k,
        fx=k.fx * scale,
        fy=k.fy * scale,
        cx=(k.cx + 0.5) * scale - 0.5,
        cy=(k.cy + 0.5) * scale - 0.5,
        width=size[0],
        height=size[1],
    )
    return replace(
        frame,
        depth_m=cv2.resize(frame.depth_m, size, interpolation=cv2.INTER_NEAREST),
        texture_rgb=cv2.resize(frame.texture_rgb, size, interpolation=cv2.INTER_LINEAR),
        mask=cv2.resize(frame.mask.view(np.uint8), size, interpolation=cv2.INTER_NEAREST).view(bool),
        intrinsics=lens,
    )


def _subject(scale: int) -> DepthSource:
    return open_subject(URI) if scale == 1 else Upscaled(scale)


def pipelined(wall_uri: str, frames: int, scale: int = 1) -> Row:
    with open_camera(URI) as camera, _subject(scale) as subject:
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
    return Row(
        result.fps,
        _number(latency["p50"]),
        _number(latency["p99"]),
        _number(result.cores_used),
        _number(result.startup_s),
        _columns(result.stage_ms),
    )


def sequential(frames: int, scale: int = 1) -> Row:
    """The peer's warm fps and frame-time percentiles (its latency: a frame waits for the
    bracket work done before it in the same thread) and its first frame as start-up."""
    with open_camera(URI) as camera, _subject(scale) as subject:
        pipeline = _pipeline(camera)
        exposure = None
        frame_ms = []
        cpu = began = 0.0
        for index in range(frames + 1):
            begin = time.perf_counter()
            if index == 1:
                cpu, began = time.process_time(), begin
            if index % 30 == 0:
                lighting = pipeline.light(camera.capture_bracket())
            host = time.thread_time()
            shading = pipeline.submit(subject.read(), lighting, exposure)
            exposure = shading.exposure
            shading.result()
            pipeline.times.add(HOST_STAGE, (time.thread_time() - host) * 1e3)
            frame_ms.append((time.perf_counter() - begin) * 1e3)
        cores = (time.process_time() - cpu) / (time.perf_counter() - began)
    first_ms, warm_ms = frame_ms[0], frame_ms[1:]
    latency = percentiles_ms(warm_ms)
    stages = _columns(pipeline.times.medians())
    return Row(
        frames / (sum(warm_ms) / 1e3),
        _number(latency["p50"]),
        _number(latency["p99"]),
        cores,
        first_ms / 1e3,
        stages,
    )


def _median(runs: list[Row]) -> Row:
    median = statistics.median
    stages = {stage for run in runs for stage in run.stage_ms}
    return Row(
        median(run.fps for run in runs),
        median(run.p50_ms for run in runs),
        median(run.p99_ms for run in runs),
        median(run.cores for run in runs),
        median(run.startup_s for run in runs),
        {stage: median(run.stage_ms.get(stage, math.nan) for run in runs) for stage in stages},
    )


def _columns(stage_ms: dict[str, float]) -> dict[str, float]:
    """The stages the tables show (:data:`STAGE_COLUMNS`) of a run's medians."""
    return {stage: ms for stage, ms in stage_ms.items() if stage in STAGE_COLUMNS}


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
    """The table of the walls and the peer at both sizes on this process's device, the stages'
    split, then the soak."""
    with tempfile.TemporaryDirectory() as folder:
        cases: dict[tuple[str, str], Callable[[], Row]] = {
            ("512²", "null:"): partial(pipelined, "null:", frames),
            ("512²", "files: (PNG + EXR)"): partial(pipelined, f"files:{folder}/both", frames),
            ("512²", "files: (PNG only)"): partial(pipelined, f"files:{folder}/png?exr=0", frames),
            ("512²", "sequential (peer)"): partial(sequential, frames),
            ("1024²", "null:"): partial(pipelined, "null:", frames, 2),
            ("1024²", "sequential (peer)"): partial(sequential, frames, 2),
        }
        medians: dict[tuple[str, str], Row] = {}
        with progress(len(cases) * repeats + bool(soak_frames), "loop") as bar:
            for name, case in cases.items():
                bar.advance(0, " ".join(name))
                runs = []
                for _ in range(repeats):
                    runs.append(case())
                    bar.step()
                medians[name] = _median(runs)
            device = runtime().device.describe()
            print_table(
                f"{device}: median of {repeats} runs of {frames} frames, fps of the warm frames",
                ("subject", "wall", "fps", "p50 ms", "p99 ms", "cores", "host ms", "device ms", "start-up s"),
                [
                    (
                        *name,
                        f"{row.fps:.1f}",
                        f"{row.p50_ms:.1f}",
                        f"{row.p99_ms:.1f}",
                        f"{row.cores:.2f}",
                        f"{row.stage_ms.get(HOST_STAGE, math.nan):.2f}",
                        f"{row.device_ms:.2f}",
                        f"{row.startup_s:.2f}",
                    )
                    for name, row in medians.items()
                ],
            )
            print_table(
                f"{device}: milliseconds per frame by stage (host: the shading thread's CPU; "
                "the rest: the device, from the queue's profile)",
                ("subject", "wall", *STAGE_COLUMNS),
                [
                    (*name, *(f"{row.stage_ms.get(stage, math.nan):.2f}" for stage in STAGE_COLUMNS))
                    for name, row in medians.items()
                    if name[1] in ("null:", "sequential (peer)")
                ],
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
