"""How fast the simulated sources run: frames per second of the fake camera and fake subject.

    station bench sources [--repeats 5]

Prints the median of repeats (each repeat times 30 grabs or reads) for the fake camera at
its default settings and at the bundled fixture's settings, a full 5-exposure bracket, and
the fake subject with and without noise. No OpenCL is involved.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from station.bench.common import parse_arguments, print_table
from station.core.console import progress
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject


def _rate(work: Callable[[], object], count: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(count):
            work()
        rates.append(count / (time.perf_counter() - start))
    return statistics.median(rates)


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=5).repeats
    cases: dict[str, tuple[Callable[[], object], int]] = {
        "fake camera 400x400 10-bit, grab": (FakeMirrorBallCamera().grab, 30),
        "fake camera 360x360 8-bit (fixture), grab": (
            FakeMirrorBallCamera(width=360, height=360, bits=8).grab,
            30,
        ),
        "fake camera 400x400, 5-exposure bracket (latency 1)": (FakeMirrorBallCamera().capture_bracket, 5),
        "fake subject 512x512, clean": (FakeSubject().read, 30),
        "fake subject 512x512, Kinect-like noise": (FakeSubject(noise=True).read, 30),
    }
    rows = []
    with progress(len(cases), "sources") as bar:
        for name, (work, count) in cases.items():
            bar.advance(0, name)
            rows.append((name, f"{_rate(work, count, repeats):.1f}"))
            bar.step()
    print_table(f"simulated sources, median of {repeats}", ("source", "per s"), rows)


if __name__ == "__main__":
    main()
