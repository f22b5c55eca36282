"""Light samplers: energy conservation (float64, suns up to 1e6× the sky) and diffuse irradiance accuracy.

Irradiance error is the nRMSE at 2000 random normals against the exact all-pixel float64
integral, the median over the real probes (when ``../shared/data`` is there) and the
procedural maps, all at 360×180.
"""

import functools

import numpy as np
import pytest

from station.core.checkout import SHARED_DATA
from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.errors import StationError
from station.core.lightset import LightSet, irradiance
from station.core.products import EnvironmentMap
from station.drivers.environments import load_environment
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.sampling import SAMPLERS, latlong_grid, median_cut, rings, variance_min
from station.report.accuracy import evaluation_maps, exact_irradiance, nrmse, unit_vectors

SOLID = latlong_solid_angles(360, 180)
NORMALS = unit_vectors(2000)
MAPS = evaluation_maps(180, SHARED_DATA / "probes")


@functools.cache
def _reference(name: str) -> np.ndarray:
    return exact_irradiance(MAPS[name], NORMALS)


def _irradiance_error(name: str, sampler, count: int) -> float:
    return nrmse(irradiance(LightSet(*sampler(MAPS[name], SOLID, count)), NORMALS), _reference(name))


@pytest.mark.stability
@pytest.mark.parametrize("name", list(SAMPLERS))
@pytest.mark.parametrize("count", [1, 16, 128, 256])
def test_every_sampler_conserves_energy_with_a_huge_single_pixel_sun(name, count):
    env = load_environment("sky", 180, sun=0.0).astype(np.float32)
    env[40, 250] = 1e6 * np.median(env)  # one texel, a million times the sky
    directions, power, solid = SAMPLERS.call(name, env, SOLID, count)
    total = (env.astype(np.float64) * SOLID[..., None]).sum(axis=(0, 1))
    np.testing.assert_allclose(power.sum(axis=0), total, rtol=1e-3)  # the 0.1%
    # What float64 tables give: each texel's power is float32 like the map (1e-7), the sums float64.
    np.testing.assert_allclose(power.sum(axis=0), total, rtol=1e-6)
    assert solid.sum() == pytest.approx(4 * np.pi, rel=1e-9)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-9)
    assert len(directions) == count


@pytest.mark.stability
@pytest.mark.parametrize("sampler", [median_cut, variance_min])
def test_the_sun_gets_its_own_light_in_its_own_direction(sampler):
    env = load_environment("sky", 180, sun=0.0).astype(np.float32)
    env[40, 250] = 1e6
    directions, power, _ = sampler(env, SOLID, 64)
    brightest = np.argmax(power[:, 0])
    assert directions[brightest] @ latlong_directions(360, 180)[40, 250] > np.cos(np.radians(0.5))


@pytest.mark.parametrize(
    "sampler, limit",
    [(median_cut, 0.004), (variance_min, 0.003), (latlong_grid, 0.008), (rings, 0.02)],
    ids=["median-cut", "variance-min", "latlong", "rings"],
)
def test_diffuse_irradiance_at_128_lights(sampler, limit, shared_data):
    """Median cut ≤ 0.4% (0.33% measured in DESIGN.md), variance minimisation ≤ 0.3%; b and c beside them.

    The figure is a median over the real probes and the procedural maps, so it needs the shared data.
    """
    errors = [_irradiance_error(name, sampler, 128) for name in MAPS]
    assert np.median(errors) <= limit


def test_more_lights_give_less_error():
    errors = [_irradiance_error("sky", variance_min, n) for n in (16, 64, 256)]
    assert errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize("name", list(SAMPLERS))
@pytest.mark.parametrize("count", [1, 2, 3, 7, 16, 64, 100, 128, 129, 255, 1000])
def test_every_sampler_returns_exactly_the_count_asked_for(name, count):
    """``--count 128`` gave 129 rings and ``--count 64`` 66 lat-long cells; now N is N."""
    directions, power, solid = SAMPLERS.call(name, MAPS["sky"], SOLID, count)
    assert len(directions) == len(power) == len(solid) == count
    assert np.all(solid > 0)


def test_a_count_the_map_cannot_hold_is_refused_with_the_reason():
    small = load_environment("panels", 8)
    env = EnvironmentMap(small, np.ones((8, 16), bool), latlong_solid_angles(16, 8), 0)
    with pytest.raises(StationError, match="at most 128"):
        LightsStage(LightsSettings("median-cut", 129))(env)
    assert LightsStage(LightsSettings("median-cut", 128))(env).count == 128  # one texel each
    with pytest.raises(
        StationError, match=r"rings made \d+ lights, not 100: some of its regions hold no texel"
    ):
        LightsStage(LightsSettings("rings", 100))(env)
