"""The Phong lobe spectrum's disk cache: bit-identical to a fresh spectrum, one entry per
exponent and pair of row counts, and never in the way."""

import logging

import pytest

from station.drivers.environments import load_environment
from station.lighting import specular
from station.lighting.irradiance import IrradiancePrefilter
from station.lighting.specular import PhongPrefilter
from tests.conftest import counted_cache


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    """A cache folder of the test's own (``$XDG_CACHE_HOME``), and a count of the spectra computed."""
    return counted_cache(tmp_path, monkeypatch, specular, "_lobe_spectrum")


def _entries(folder):
    return sorted(folder.glob("phong-spectrum-*.npz"))


def _same_bits(a, b):
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_a_cached_spectrum_is_bit_identical_to_one_computed_afresh(cache_home):
    folder, computed = cache_home
    env = load_environment("panels", 32)
    first = PhongPrefilter(20, 64, 32)
    again = PhongPrefilter(20, 64, 32)
    assert len(computed) == 1 and len(_entries(folder)) == 1  # the second came from disk
    fresh = specular._lobe_spectrum(20.0, first.height, 32)
    assert _same_bits(again.spectrum, fresh) and _same_bits(first.spectrum, fresh)
    assert again.spectrum.flags.c_contiguous
    assert _same_bits(again(env).radiance, first(env).radiance)
    assert not list(folder.glob(".*"))  # no temporary file left behind


def test_the_spectrum_in_blocks_of_rows_is_the_spectrum_at_once(monkeypatch):
    """The row blocks (CHUNK_BYTES) change nothing: one row at a time gives the bits of one
    block holding every row."""
    at_once = specular._lobe_spectrum(20.0, 40, 32)
    monkeypatch.setattr(specular, "CHUNK_BYTES", 1)
    assert _same_bits(specular._lobe_spectrum(20.0, 40, 32), at_once)
    monkeypatch.setattr(specular, "CHUNK_BYTES", 3 * 32 * 64 * 8)  # 3 rows: a short last block
    assert _same_bits(specular._lobe_spectrum(20.0, 40, 32), at_once)


@pytest.mark.parametrize(
    "shininess, width, height, rows",
    [(21, 64, 32, None), (20.5, 64, 32, None), (20, 128, 64, None), (20, 64, 32, 40)],
)
def test_every_input_keys_an_entry_of_its_own(cache_home, shininess, width, height, rows):
    folder, computed = cache_home
    PhongPrefilter(20, 64, 32)
    other = PhongPrefilter(shininess, width, height, height=rows)
    assert len(computed) == 2 and len(_entries(folder)) == 2
    assert _same_bits(other.spectrum, specular._lobe_spectrum(float(shininess), other.height, height))


def test_the_irradiance_map_uses_the_cache_too(cache_home):
    folder, computed = cache_home
    env = load_environment("panels", 32)
    first = IrradiancePrefilter(64, 32)
    again = IrradiancePrefilter(64, 32)
    assert len(computed) == 1 and len(_entries(folder)) == 1
    assert _same_bits(again(env), first(env))
    PhongPrefilter(1.0, 64, 32)  # n = 1 at the rows it picks itself, not the irradiance map's
    assert len(computed) == 2 and len(_entries(folder)) == 2


def test_a_new_format_version_does_not_read_old_entries(cache_home, monkeypatch):
    folder, computed = cache_home
    PhongPrefilter(20, 64, 32)
    monkeypatch.setattr(specular, "SPECTRUM_VERSION", specular.SPECTRUM_VERSION + 1)
    PhongPrefilter(20, 64, 32)
    assert len(computed) == 2 and len(_entries(folder)) == 2


@pytest.mark.parametrize("damage", [b"", b"not a zip file", None])
def test_a_corrupt_entry_is_recomputed_and_logged(cache_home, caplog, damage):
    folder, computed = cache_home
    expected = PhongPrefilter(20, 64, 32).spectrum
    (entry,) = _entries(folder)
    data = entry.read_bytes()
    entry.write_bytes(data[: len(data) // 2] if damage is None else damage)  # None: truncated
    with caplog.at_level(logging.DEBUG, logger="station.core.cache"):
        again = PhongPrefilter(20, 64, 32)
    assert len(computed) == 2 and _same_bits(again.spectrum, expected)
    assert any("unusable" in record.getMessage() for record in caplog.records)
    assert _same_bits(PhongPrefilter(20, 64, 32).spectrum, expected) and len(computed) == 2  # rewritten


def test_a_spectrum_over_the_size_cap_is_computed_each_time(cache_home, monkeypatch):
    folder, computed = cache_home
    small = PhongPrefilter(20, 64, 32)
    monkeypatch.setattr(specular, "MAX_CACHED_BYTES", small.spectrum.nbytes - 1)
    large = [PhongPrefilter(20, 64, 32), PhongPrefilter(20, 128, 64)]
    assert len(computed) == 3 and len(_entries(folder)) == 1  # the first, cached under the real cap
    assert _same_bits(large[0].spectrum, small.spectrum)


def test_an_unwritable_cache_folder_is_no_failure(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder would go")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocked))
    monkeypatch.delenv("STATION_CACHE_DIR", raising=False)
    prefilter = PhongPrefilter(20, 64, 32)
    assert _same_bits(prefilter.spectrum, specular._lobe_spectrum(20.0, prefilter.height, 32))


def test_a_mirror_prefilter_has_no_spectrum_to_cache(cache_home):
    folder, computed = cache_home
    assert PhongPrefilter(1e7, 64, 32).mirror
    assert not computed and not _entries(folder)
