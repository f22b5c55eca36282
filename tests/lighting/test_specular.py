"""Prefiltered Phong specular maps against the exact all-pixel lobe integral.

The issue asks for ≤ 2.5% nRMSE at n = 50 and ≤ 0.5% at n = 10 (median over the maps of
:func:`station.report.accuracy.evaluation_maps`); ``station bench specular`` measured 0.20% and 0.21%.
"""

import numpy as np
import pytest

from station.core.checkout import SHARED_DATA
from station.core.envmap import latlong_directions, sample_latlong
from station.core.errors import StationError
from station.drivers.environments import load_environment
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import evaluation_maps, exact_lobe, nrmse, unit_vectors

REFLECTIONS = unit_vectors(2000, seed=1)


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """The lobe spectra go to the test's own cache folder, not the user's (``$XDG_CACHE_HOME``)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("STATION_CACHE_DIR", raising=False)


@pytest.mark.parametrize("shininess, limit", [(10, 0.005), (50, 0.025)])
def test_prefiltered_lobe_is_within_the_issue_limits(shininess, limit):
    prefilter = PhongPrefilter(shininess)
    errors = [
        nrmse(prefilter(env).lobe_integral(REFLECTIONS), exact_lobe(env, REFLECTIONS, shininess))
        for env in evaluation_maps(180, SHARED_DATA / "probes").values()
    ]
    assert np.median(errors) <= limit
    assert max(errors) <= 2 * limit


@pytest.mark.parametrize(
    "shininess, rtol", [(0.0, 2e-3), (1.0, 2e-3), (10.0, 2e-3), (50.0, 2e-3), (1000.0, 1e-2)]
)
def test_a_constant_sky_gives_the_lobe_integral_exactly(shininess, rtol):
    """∫ max(0, cos)^n dΩ = 2π / (n + 1) over the hemisphere, to the 1° grid's quadrature
    (at n = 1000 the lobe is 2.6° wide, and the texel-centre sum is 0.7% off near the poles)."""
    env = np.full((180, 360, 3), 2.0, np.float32)
    lobe = PhongPrefilter(shininess)(env).lobe_integral(REFLECTIONS)
    np.testing.assert_allclose(lobe, 2.0 * 2.0 * np.pi / (shininess + 1.0), rtol=rtol)


@pytest.mark.stability
def test_a_sun_1e5_times_the_sky_stays_in_place_and_keeps_its_energy():
    env = load_environment("sky", 180, sun=0.0).astype(np.float32)
    env[50, 200] = 1e5 * np.median(env)
    sun = latlong_directions(360, 180)[50, 200]
    specular = PhongPrefilter(50)(env)
    at_sun = specular.lobe_integral(sun[None])[0]
    np.testing.assert_allclose(at_sun, exact_lobe(env, sun[None], 50)[0], rtol=0.01)
    opposite = specular.lobe_integral(-sun[None])[0]  # far from the sun: the sky only, no ringing
    np.testing.assert_allclose(opposite, exact_lobe(env, -sun[None], 50)[0], rtol=0.01)
    assert np.all(specular.radiance >= 0) and np.all(np.isfinite(specular.radiance))


def test_a_lobe_narrower_than_a_texel_is_the_mirror_image():
    env = load_environment("panels", 180)
    specular = PhongPrefilter(1e7)(env)
    assert np.all(np.isfinite(specular.radiance))
    np.testing.assert_allclose(
        specular.lobe_integral(REFLECTIONS) * (1e7 + 1) / (2 * np.pi),
        sample_latlong(env, REFLECTIONS),
        rtol=1e-5,
    )


def test_bad_maps_and_exponents_are_refused():
    with pytest.raises(StationError, match="not negative"):
        PhongPrefilter(-1.0)
    with pytest.raises(StationError, match="not 2:1"):
        PhongPrefilter(10, 100, 100)
    prefilter = PhongPrefilter(10)
    with pytest.raises(StationError, match="for 360×180 maps"):
        prefilter(np.zeros((90, 180, 3), np.float32))
    bad = np.zeros((180, 360, 3), np.float32)
    bad[3, 3] = np.inf
    with pytest.raises(StationError, match="NaN or inf"):
        prefilter(bad)
