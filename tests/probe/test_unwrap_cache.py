"""The unwrap tables' disk cache: keyed by every input, whole or not at all, and never in the way."""

import logging

import numpy as np
import pytest

from station.core import cache
from station.core.frames import Intrinsics
from station.core.mirrorball import BallGeometry
from station.probe import unwrap
from station.probe.unwrap import EnvmapSettings, UnwrapStage, unwrap_tables
from tests.conftest import counted_cache

LENS = Intrinsics(fx=400.0, fy=400.0, cx=47.5, cy=47.5, width=96, height=96)
BALL = BallGeometry((0.0, 0.0, -0.5), 0.05)


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    """A cache folder of the test's own (``$XDG_CACHE_HOME``), and a count of the bisections run."""
    return counted_cache(tmp_path, monkeypatch, unwrap, "_compute_tables")


def _entries(folder):
    return sorted(folder.glob("unwrap-*.npz"))


def test_a_cached_entry_holds_the_arrays_computed_afresh(cache_home):
    folder, computed = cache_home
    first = unwrap_tables(BALL, LENS, 64, 32)
    again = unwrap_tables(BALL, LENS, 64, 32)
    fresh = unwrap._compute_tables(BALL, LENS, 64, 32)
    assert len(computed) == 2 and len(_entries(folder)) == 1  # the second call came from disk
    for name in ("map_x", "map_y", "valid"):
        assert again[name].dtype == fresh[name].dtype == first[name].dtype
        np.testing.assert_array_equal(again[name], fresh[name])
    assert fresh["valid"].any() and not fresh["valid"].all()
    assert not list(folder.glob(".*"))  # no temporary file left behind


def test_a_stage_from_the_cache_unwraps_as_one_computed_afresh(cache_home):
    _, computed = cache_home
    settings = EnvmapSettings(32, 16, supersample=2)
    fresh = UnwrapStage(BALL, LENS, settings)
    cached = UnwrapStage(BALL, LENS, settings)
    assert len(computed) == 1
    np.testing.assert_array_equal(cached.map_x, fresh.map_x)
    np.testing.assert_array_equal(cached.inverse_weight, fresh.inverse_weight)
    np.testing.assert_array_equal(cached.valid, fresh.valid)


@pytest.mark.parametrize(
    "ball, lens, size",
    [
        (BallGeometry((0.0, 0.0, -0.5), 0.06), LENS, (64, 32)),
        (BallGeometry((0.01, 0.0, -0.5), 0.05), LENS, (64, 32)),
        (BALL, Intrinsics(fx=401.0, fy=400.0, cx=47.5, cy=47.5, width=96, height=96), (64, 32)),
        (BALL, Intrinsics(fx=400.0, fy=400.0, cx=47.5, cy=47.5, width=96, height=97), (64, 32)),
        (BALL, LENS, (128, 64)),  # another map size or supersampling
    ],
)
def test_every_input_keys_an_entry_of_its_own(cache_home, ball, lens, size):
    folder, computed = cache_home
    unwrap_tables(BALL, LENS, 64, 32)
    other = unwrap_tables(ball, lens, *size)
    assert len(computed) == 2 and len(_entries(folder)) == 2
    np.testing.assert_array_equal(other["map_x"], unwrap._compute_tables(ball, lens, *size)["map_x"])


def test_a_new_format_version_does_not_read_old_entries(cache_home, monkeypatch):
    folder, computed = cache_home
    unwrap_tables(BALL, LENS, 64, 32)
    monkeypatch.setattr(unwrap, "TABLES_VERSION", unwrap.TABLES_VERSION + 1)
    unwrap_tables(BALL, LENS, 64, 32)
    assert len(computed) == 2 and len(_entries(folder)) == 2


@pytest.mark.parametrize("damage", [b"", b"not a zip file", None])
def test_a_corrupt_entry_is_recomputed_and_logged(cache_home, caplog, damage):
    folder, computed = cache_home
    expected = unwrap_tables(BALL, LENS, 64, 32)
    (entry,) = _entries(folder)
    data = entry.read_bytes()
    entry.write_bytes(data[: len(data) // 2] if damage is None else damage)  # None: truncated
    with caplog.at_level(logging.DEBUG, logger="station.core.cache"):
        again = unwrap_tables(BALL, LENS, 64, 32)
    assert len(computed) == 2
    np.testing.assert_array_equal(again["map_y"], expected["map_y"])
    assert any("unusable" in record.getMessage() for record in caplog.records)
    assert unwrap_tables(BALL, LENS, 64, 32)["valid"].any() and len(computed) == 2  # rewritten whole


def test_an_entry_for_other_inputs_under_the_same_name_is_a_miss(cache_home):
    folder, _ = cache_home
    key = {"version": 1, "what": "a"}
    cache.save_arrays("test", key, {"x": np.arange(3)})
    (entry,) = folder.glob("test-*.npz")
    cache.save_arrays("test", {"version": 1, "what": "b"}, {"x": np.arange(4)})
    (other,) = set(folder.glob("test-*.npz")) - {entry}
    other.replace(entry)  # b's arrays where a's digest points
    assert cache.load_arrays("test", key) is None


def test_an_unwritable_cache_folder_is_no_failure(tmp_path, monkeypatch, caplog):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder would go")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocked))
    monkeypatch.delenv("STATION_CACHE_DIR", raising=False)
    with caplog.at_level(logging.DEBUG, logger="station.core.cache"):
        tables = unwrap_tables(BALL, LENS, 64, 32)
    assert tables["valid"].any()
    assert any("cannot write" in record.getMessage() for record in caplog.records)


def test_the_cache_folder_follows_xdg_cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("STATION_CACHE_DIR", raising=False)
    assert cache.cache_dir() == tmp_path / "station"
    monkeypatch.setenv("XDG_CACHE_HOME", "")
    monkeypatch.delenv("STATION_CACHE_DIR", raising=False)
    assert cache.cache_dir().parts[-2:] == (".cache", "station")


def test_only_the_entries_used_last_are_kept(cache_home, monkeypatch):
    folder, computed = cache_home
    monkeypatch.setattr(cache, "KEEP", 2)
    unwrap_tables(BALL, LENS, 16, 8)
    unwrap_tables(BALL, LENS, 32, 16)
    unwrap_tables(BALL, LENS, 16, 8)  # used again: now the newest
    unwrap_tables(BALL, LENS, 64, 32)  # a third: the oldest (32×16) goes
    assert len(_entries(folder)) == 2 and len(computed) == 3
    unwrap_tables(BALL, LENS, 16, 8)
    assert len(computed) == 3
    unwrap_tables(BALL, LENS, 32, 16)
    assert len(computed) == 4
