"""``station report --quick``: every sweep's table, CSV and plot, the default preset's reason,
and the stability cases, from the command line as CI runs it."""

import csv

import pytest

from station.cli import main
from station.report.sweeps import SWEEPS


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    assert main(["report", "--quick", "--out", str(folder)]) == 0
    return folder


def test_every_sweep_has_a_table_and_a_csv_of_error_against_time(report):
    text = (report / "report.md").read_text()
    skipped_when_quick = {"memorial", "real_probes"}  # the real-data sweeps run in the full report
    assert text.count("(No rows: skipped in this run.)") == len(skipped_when_quick)
    for name in set(SWEEPS) - skipped_when_quick:
        rows = list(csv.DictReader((report / f"{name}.csv").open()))
        assert rows, name
        columns = set(rows[0])
        assert any(c.startswith("error") or c in ("max_rel", "nrmse") for c in columns), name
        assert any(c.endswith("_ms") or c == "ms" for c in columns), name
        assert f"[{name}.csv]" in text
    assert "PoCL" in text  # the OpenCL platform is named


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
