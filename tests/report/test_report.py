"""``station report --quick``: every sweep's table, CSV and plot, the default preset's reason,
the stability cases, and a section that cannot run saying so and why, from the command line as
CI runs it; the plots' labels, lines and ticks."""

import csv
import itertools

import pytest

from station.cli import main
from station.core import checkout
from station.report import _stability_cases
from station.report.output import draw_plot
from station.report.sweeps import SWEEPS, Budget
from station.report.sweeps.chain import fixture_sweep
from station.report.sweeps.common import Plot, Table
from station.report.sweeps.hdr import memorial_sweep

QUICK_ONLY = {"memorial", "real_probes"}
"""The real-data sweeps: the full report runs them, the quick one says it left them out."""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The quick report on a machine without ../shared/data (as a wheel or CI has it)."""
    folder = tmp_path_factory.mktemp("report")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(checkout, "SHARED_DATA", tmp_path_factory.mktemp("no_shared_data"))
        assert main(["report", "--quick", "--out", str(folder)]) == 0
    return folder


def test_every_sweep_has_a_table_and_a_csv_of_error_against_time(report):
    text = (report / "report.md").read_text()
    for name in set(SWEEPS) - QUICK_ONLY:
        rows = list(csv.DictReader((report / f"{name}.csv").open()))
        assert rows, name
        columns = set(rows[0])
        assert any(c.startswith("error") or c in ("max_rel", "nrmse") for c in columns), name
        assert any(c.endswith("_ms") or c == "ms" for c in columns), name
        assert f"[{name}.csv]" in text
    assert "PoCL" in text  # the OpenCL platform is named


def test_sections_that_did_not_run_say_why(report):
    text = (report / "report.md").read_text()
    for name in QUICK_ONLY:
        section = text.split(f"## {SWEEPS[name].title}\n")[1].split("\n## ")[0]
        assert "**Not run:** The quick report leaves it out" in section, name
    normals = text.split(f"## {SWEEPS['normals'].title}\n")[1].split("\n## ")[0]
    assert "**Left out:** The real Kinect rows, which the quick report does not measure." in normals


def test_without_the_data_or_the_tests_the_sections_name_what_is_missing(tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setattr(checkout, "SHARED_DATA", empty)
    monkeypatch.setattr(checkout, "TESTS", empty / "tests")
    monkeypatch.setattr(checkout, "DEMO_FIXTURE", empty / "fixture")
    full = Budget(quick=False, repeats=1)
    memorial = memorial_sweep(None, None, full)
    assert not memorial.rows and "The real Memorial sequence is not on this machine" in memorial.left_out
    assert str(empty / "memorial") in memorial.left_out and "wheel" in memorial.left_out
    fixture = fixture_sweep(None, None, full)
    assert not fixture.rows and "The bundled fixture is missing" in fixture.left_out
    stability = _stability_cases()
    assert "**Not run:**" in stability and str(empty / "tests") in stability


def test_the_report_names_the_default_preset_and_checks_the_papers_claim(report):
    text = (report / "report.md").read_text()
    assert "`station run` uses the **balanced** preset" in text
    assert "nearly half the work" in text


def test_the_report_lists_the_stability_cases(report):
    text = (report / "report.md").read_text()
    assert "## Stability suite" in text
    assert "`test_debevec_lambda_sweep_stays_finite_and_monotonic`" in text


def test_plots_are_drawn(report):
    assert (report / "presets.png").is_file() and (report / "lights.png").is_file()


def _sweep_table(plot: Plot) -> Table:
    """A sampler × count sweep whose times span a decade and errors three, like the lights'."""
    rows = [
        {"sampler": sampler, "count": count, "ms": scale * count / 16, "error": 0.3 / count / scale}
        for sampler, scale in (("median-cut", 1.0), ("rings", 1.3))
        for count in (16, 32, 64, 128, 256)
    ]
    return Table("lights", "Lights", "", rows, plot)


def _visible_labels(axis, renderer):
    low, high = sorted(axis.get_view_interval())
    return [
        label
        for tick, label in zip(axis.get_majorticklocs(), axis.get_ticklabels(), strict=True)
        if low <= tick <= high and label.get_visible() and label.get_text()
    ]


@pytest.mark.parametrize("ordered", [True, False])
def test_points_are_labelled_and_joined_only_along_an_ordered_sweep(ordered):
    plot = Plot(
        "ms", "error", "sampler", "count", ordered=ordered, default=(("sampler", "rings"), ("count", 64))
    )
    figure = draw_plot(_sweep_table(plot))
    axes = figure.axes[0]
    assert sorted(text.get_text() for text in axes.texts) == sorted(["16", "32", "64", "128", "256"] * 2)
    series = [line for line in axes.get_lines() if line.get_label() in ("median-cut", "rings")]
    assert len(series) == 2 and all((line.get_linestyle() != "None") == ordered for line in series)
    (ring,) = [line for line in axes.get_lines() if line.get_label() == "station default"]
    assert list(ring.get_xdata()) == [pytest.approx(1.3 * 64 / 16)]  # ringed: rings' 64, the default
    assert axes.get_xscale() == "log" and axes.get_yscale() == "log"


def test_tick_labels_never_overlap():
    tight = [
        {"preset": p, "frame_ms": ms, "error_interior": e}
        for p, ms, e in (("fast", 14.6, 0.0484), ("balanced", 17.1, 0.0482), ("reference", 10.7, 0.0040))
    ]
    plots = [
        _sweep_table(Plot("ms", "error", "sampler", "count", ordered=True)),
        Table("presets", "Presets", "", tight, Plot("frame_ms", "error_interior", label="preset")),
    ]
    for table in plots:
        figure = draw_plot(table)
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        for axis in (figure.axes[0].xaxis, figure.axes[0].yaxis):
            boxes = [label.get_window_extent(renderer) for label in _visible_labels(axis, renderer)]
            assert len(boxes) >= 2, (table.name, axis.axis_name)
            assert not any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2)), (
                table.name,
                axis.axis_name,
            )
