"""A Site A that moves: lighting latency, flicker, accuracy while moving, ghosting and mains flicker.

    station bench dynamics [--quick] [--scene NAME ...] [--compute-ms MS]

Each moving scene of :mod:`station.report.dynamics.cases` is filmed by the fake camera (4
exposures, 30 fps) and lit by the real stages on a simulated lighting thread
(:mod:`station.report.dynamics.simulate`); the wall (60 fps) is measured against the fake's
truth (:mod:`station.report.dynamics.measures`). The first table is every scene before and
after (the defaults with the exposure cycle); the sweeps then vary, on the scenes each is
about, what a site can choose: ``lighting_interval_s`` × ``reuse_threshold``, the temporal
filter's ``smoothing_s``, coherent or fresh lights on the point-light paths, and deghosting.
Each update costs what it cost in this process on the selected OpenCL device (the first
update, with the OpenCL builds, is made before the scene starts), unless ``--compute-ms``
fixes it.
"""

from __future__ import annotations

import math
from typing import Any

from station.bench.common import arguments, parse, print_table
from station.core.console import progress
from station.kernels.runtime import runtime
from station.report.dynamics.cases import SCENES, comparison, measure, sweeps

COLUMNS = {
    "scene": "scene",
    "settings": "settings",
    "updates": "updates",
    "update_ms": "update ms",
    "latency_p50_ms": "latency p50 ms",
    "latency_p99_ms": "p99 ms",
    "missed": "steps never reached",
    "excess_flicker": "excess flicker",
    "moving_nrmse": "moving nRMSE",
    "ghost_error": "ghost error",
    "ghost_share": "ghost share",
    "merged_spread": "merged spread",
    "map_spread": "map spread",
    "wall_change_max": "wall max Δ",
    "discarded": "discarded",
}
"""Each figure of a row (:func:`station.report.dynamics.cases.measure`) and its column's title."""
PERCENT = set(list(COLUMNS)[7:14])
"""The figures that are shares, shown in per cent: excess flicker to the wall's largest change."""


def _cell(key: str, value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "never"
    if isinstance(value, float) and math.isnan(value):
        return "n/a"  # a spread of fewer than two maps: every later lighting reused the first
    if key in PERCENT:
        return f"{100 * value:.2f}%"
    if isinstance(value, float):
        return f"{value:.0f}" if key.endswith("_ms") and value >= 10 else f"{value:.1f}"
    return str(value)


def main() -> None:
    parser = arguments(__doc__ or "", repeats=1)
    parser.add_argument("--quick", action="store_true", help="shorter scenes and fewer sweep points")
    parser.add_argument("--scene", action="append", choices=list(SCENES), help="only these scenes")
    parser.add_argument(
        "--compute-ms", type=float, help="fix each lighting update's cost instead of timing it"
    )
    parser.add_argument("--no-sweeps", action="store_true", help="only the before/after table")
    args = parse(parser)
    scenes = args.scene or list(SCENES)
    compute_s = None if args.compute_ms is None else args.compute_ms / 1e3
    shorten = 0.5 if args.quick else 1.0
    first = comparison(scenes)
    rest = [] if args.no_sweeps else sweeps(set(scenes), args.quick)
    rows: list[dict[str, Any]] = []
    print(f"OpenCL: {runtime().device.describe()}")
    with progress(len(first) + len(rest), "dynamics") as bar:
        for case in [*first, *rest]:
            bar.advance(0, f"{case.scene.name}, {case.label}")
            rows.append(measure(case, compute_s, case.scene.seconds * shorten))
            bar.step()
    cost = "measured" if compute_s is None else f"fixed at {args.compute_ms:g} ms"
    title = f"a moving Site A, 4 exposures at 30 fps, wall at 60 fps (updates {cost})"
    cells = [[_cell(key, row.get(key)) for key in COLUMNS] for row in rows]
    print_table(title, tuple(COLUMNS.values()), cells[: len(first)])
    if rest:
        print_table("what a site can choose", tuple(COLUMNS.values()), cells[len(first) :])


if __name__ == "__main__":
    main()
