"""``station report --out DIR [--quick]``: error against run time for every approximation knob.

It runs the sweeps of :mod:`station.report.sweeps` on the fakes (whose truth is known) and
writes ``DIR/report.md``, one CSV per sweep and one error-against-time
plot per sweep. ``report.md`` also names the preset ``station run`` uses and why, checks
the paper's "nearly half the work" claim for the 4-neighbour normals, and lists the
stability suite's cases (``tests/stability`` and the tests marked ``stability``, in a
source checkout). A section that cannot run here (the real data of ``../shared/data``, the
tests of a source checkout, rows the quick report leaves out) says so and why.

``--quick`` (for CI) measures fewer light counts, smaller maps and fewer repeats.
"""

from __future__ import annotations

import ast
import platform
import time
from pathlib import Path

from station.core import checkout
from station.core.console import progress
from station.core.errors import StationError
from station.kernels.runtime import runtime
from station.report.output import markdown_table, write_csv, write_plot
from station.report.scene import Scene
from station.report.sweeps import DEFAULT_PRESET, PRESETS, SWEEPS, Budget, RelightTiming, Table

__all__ = ["build_report"]


def build_report(out: str | Path, *, quick: bool = False) -> Path:
    """Run every sweep and write the report into ``out``; the path of ``report.md``."""
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise StationError(f"report folder {folder} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    budget = Budget(quick=quick, repeats=3 if quick else 9)
    start = time.perf_counter()
    tables: list[Table] = []
    with progress(len(SWEEPS) + 1, "report") as bar:
        bar.advance(0, "the scene and its references")
        scene = Scene.sky(64 if quick else 128, 64 if quick else 128)
        timing = RelightTiming(budget)
        for name, sweep in SWEEPS.items():
            bar.step(f"sweep {name}")
            tables.append(sweep(scene, timing, budget))
        bar.step("writing")
    sections = [_section(folder, table) for table in tables]
    by_name = {table.name: table for table in tables}
    text = "\n".join(
        [
            _header(quick, time.perf_counter() - start),
            _default_preset(by_name["presets"]),
            _half_the_work(by_name["normals"]),
            *sections,
            _stability_cases(),
        ]
    )
    path = folder / "report.md"
    path.write_text(text, encoding="utf-8")
    return path


def _section(folder: Path, table: Table) -> str:
    """One sweep's section: what it measured, its table, plot and CSV, and what it left out and why."""
    lines = [f"## {table.title}", "", table.note, ""]
    if table.left_out is not None:
        lines += [f"**{'Left out' if table.rows else 'Not run'}:** {table.left_out}", ""]
    if table.rows:
        csv_path = write_csv(folder, table)
        plot = write_plot(folder, table)
        lines += [markdown_table(table), ""]
        lines += [f"![{table.title}]({plot.name})", ""] if plot else []
        lines += [f"Data: [{csv_path.name}]({csv_path.name})"]
    elif table.left_out is None:
        lines += ["**Not run:** the sweep measured no rows on this machine."]
    return "\n".join(lines).rstrip() + "\n"


def _header(quick: bool, seconds: float) -> str:
    device = runtime().device.describe()
    lines = [
        "# Station: error against run time",
        "",
        f"{'Quick' if quick else 'Full'} report, {time.strftime('%Y-%m-%d %H:%M')} on {platform.node()} "
        f"({platform.processor() or platform.machine()}), {seconds:.0f} s. OpenCL times: {device}; "
        "numpy times on the same CPU. Times are medians of repeats on a shared machine: compare "
        "rows of one report, not across runs.",
    ]
    return "\n".join(lines) + "\n"


def _default_preset(presets: Table) -> str:
    rows = {row["preset"]: row for row in presets.rows}
    chosen, reference, fast = rows[DEFAULT_PRESET], rows["reference"], rows["fast"]
    settings = PRESETS[DEFAULT_PRESET]
    return (
        f"## Default\n\n`station run` uses the **{DEFAULT_PRESET}** preset ({settings.lights.count} "
        f"{settings.lights.method} lights, {settings.relight.diffuse} diffuse, "
        f"{settings.relight.specular} specular, {settings.normals.method} normals). "
        f"On the whole-frame plot it costs {chosen['frame_ms']:.1f} ms a frame and "
        f"{chosen['lighting_ms']:.0f} ms a bracket for {chosen['error_interior']:.2%} error off the "
        f"silhouettes; the reference costs {reference['frame_ms']:.1f} ms a frame but "
        f"{reference['lighting_ms']:.0f} ms a bracket for {reference['error_interior']:.2%}, and fast "
        f"{fast['frame_ms']:.1f} ms and {fast['lighting_ms']:.0f} ms for {fast['error_interior']:.2%}. "
        f"Frames cost about the same, so the choice is the bracket: {DEFAULT_PRESET}'s leaves the "
        "second core free for a live camera's several brackets a second and for a recording wall, "
        "where the reference's would take most of it. A site whose light changes rarely can "
        "choose the reference's settings in its config and gain the lower error.\n"
    )


def _half_the_work(normals: Table) -> str:
    rows = {(row["depth"], row["method"]): row for row in normals.rows}
    four, eight = rows[("clean", "four")], rows[("clean", "eight")]
    return (
        "## The paper's claim: 4 neighbours do nearly half the work of 8\n\n"
        f"Per 512² frame the 4-neighbour form took {four['numpy_ms'] / eight['numpy_ms']:.2f}× the "
        f"8-triangle form's time in numpy and {four['opencl_ms'] / eight['opencl_ms']:.2f}× on OpenCL, "
        f"for {four['error_deg']:.3f}° against {eight['error_deg']:.3f}° mean error on clean depth.\n"
    )


def _stability_cases() -> str:
    """Every test of ``tests/stability`` and every test elsewhere marked ``stability``, by file."""
    tests = checkout.TESTS
    if not tests.is_dir():
        return (
            "## Stability suite\n\n**Not run:** the stability cases are listed from the tests of a "
            f"source checkout, and this installation has none ({tests} is absent).\n"
        )
    lines = [
        "## Stability suite",
        "",
        "Each stiff or extreme case is a named test of the default test run: `tests/stability/`, "
        "and the tests elsewhere marked `@pytest.mark.stability`.",
    ]
    for path in sorted(tests.rglob("test_*.py")):
        every = path.parent.name == "stability"
        cases = [
            node
            for node in ast.parse(path.read_text(encoding="utf-8")).body
            if isinstance(node, ast.FunctionDef)
            and node.name.startswith("test_")
            and (every or any("stability" in ast.unparse(d) for d in node.decorator_list))
        ]
        if cases:
            lines += ["", f"**{path.relative_to(tests.parent)}**", ""]
        for node in cases:
            doc = ast.get_docstring(node)
            lines.append(f"- `{node.name}`" + (f": {doc.splitlines()[0]}" if doc else ""))
    return "\n".join(lines) + "\n"
