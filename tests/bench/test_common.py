"""The benchmarks' shared table: columns line up, numbers right-aligned, words left-aligned."""

import pytest

from station.bench.common import format_table


def test_columns_line_up_and_never_run_together():
    text = format_table(
        ("path", "lights", "call ms", "of FMA peak"),
        [("lights", 16, "2.47", "48%"), ("lights+map", 512, "13.26", "4%"), ("sh9+map", 64, 1.23456, "")],
    )
    lines = text.splitlines()
    assert lines == [
        "path        lights  call ms  of FMA peak",
        "lights          16     2.47          48%",
        "lights+map     512    13.26           4%",
        "sh9+map         64    1.235",
    ]
    assert "48%13.26" not in text


def test_a_row_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="every row needs 2 cells"):
        format_table(("a", "b"), [("1",)])
