"""The dynamics benchmark's rows on the fake's truth: mains flicker held off the wall, and the
table's cells for a step never reached and a spread of one map."""

from __future__ import annotations

import math

from station.bench.dynamics import _cell
from station.report.dynamics.cases import PRESETS, SCENES, Case, base_settings, measure

COMPUTE_S = 0.03
"""Each update's cost, fixed: the figures then do not depend on this machine's speed."""


def test_mains_flicker_at_100_hz_stays_off_the_wall_once_it_is_found():
    after = PRESETS["after"](base_settings())
    row = measure(Case(SCENES["mains 100 Hz"], "after", after), COMPUTE_S, seconds=2.5)
    assert row["updates"] >= 5 and row["discarded"] <= 3  # only before the first report
    assert row["merged_spread"] < 0.05  # the lamp's merge pulses ±30% without the compensation
    assert row["wall_change_max"] < 0.01  # the aim: no visible pulsing


def test_the_bracket_of_before_discards_every_flickering_bracket():
    before = PRESETS["before"](base_settings())
    row = measure(Case(SCENES["mains 100 Hz"], "before", before), COMPUTE_S, seconds=2.0)
    assert row["updates"] == 0 and row["discarded"] >= 1


def test_cells_say_never_and_n_a_rather_than_inf_and_nan():
    assert _cell("latency_p99_ms", math.inf) == "never"
    assert _cell("map_spread", math.nan) == "n/a"
    assert _cell("excess_flicker", 0.0012) == "0.12%"
