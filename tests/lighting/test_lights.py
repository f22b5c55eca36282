"""The lights stage: energy, irradiance against the all-pixel integral, the light-set file."""

import numpy as np
import pytest

from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.errors import StationError
from station.core.imageio import write_image
from station.core.lightset import LightSet, irradiance
from station.core.products import EnvironmentMap
from station.drivers.environments import load_environment
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.lighting.lights import LightsSettings, LightsStage
from tests.conftest import run_station

PROBE = {"width": 160, "height": 160, "env_height": 128, "supersample": 2}


def _env(radiance):
    height, width = radiance.shape[:2]
    return EnvironmentMap(radiance, np.ones((height, width), bool), latlong_solid_angles(width, height), 0)


@pytest.mark.parametrize("count", [16, 144, 256])
def test_lat_long_lights_conserve_energy_and_approximate_irradiance(count):
    radiance = FakeMirrorBallCamera(**PROBE, env="sky", sun=1e5).truth.environment
    env = _env(radiance)
    lights = LightsStage(LightsSettings("latlong", count))(env)
    assert abs(lights.count - count) <= count * 0.15
    total = (radiance.astype(np.float64) * env.solid_angle_sr[..., None]).sum(axis=(0, 1))
    np.testing.assert_allclose(lights.power_rgb.sum(axis=0), total, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(lights.directions, axis=1), 1.0, atol=1e-12)
    normals = latlong_directions(16, 8).reshape(-1, 3)
    all_pixels = LightSet(
        latlong_directions(*radiance.shape[1::-1]).reshape(-1, 3),
        (radiance.astype(np.float64) * env.solid_angle_sr[..., None]).reshape(-1, 3),
        env.solid_angle_sr.reshape(-1),
    )
    reference = irradiance(all_pixels, normals)
    error = np.sqrt(np.mean((irradiance(lights, normals) - reference) ** 2)) / np.sqrt(np.mean(reference**2))
    assert error < (0.05 if count >= 144 else 0.15)


def test_light_sets_round_trip_through_json(tmp_path):
    env = _env(FakeMirrorBallCamera(**PROBE, env="panels").truth.environment)
    lights = LightsStage(LightsSettings("latlong", 32), irradiance=True)(env)
    lights.save(tmp_path / "lights.json")
    again = LightSet.load(tmp_path / "lights.json")
    np.testing.assert_array_equal(again.power_rgb, lights.power_rgb)
    assert lights.irradiance is not None and again.irradiance is not None
    np.testing.assert_array_equal(again.irradiance, lights.irradiance)  # float32 survives JSON exactly
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(StationError, match="is not a station light set"):
        LightSet.load(tmp_path / "bad.json")


def test_lights_refuse_non_finite_maps_and_bad_settings():
    radiance = np.ones((8, 16, 3), np.float32)
    radiance[0, 0] = np.nan
    with pytest.raises(StationError, match="NaN or inf"):
        LightsStage(LightsSettings("latlong", 8))(_env(radiance))
    with pytest.raises(StationError, match="unknown light sampler"):
        LightsStage(LightsSettings("random", 8))
    with pytest.raises(StationError, match="light count 0"):
        LightsStage(LightsSettings("latlong", 0))


def test_station_lights_makes_exactly_the_count_and_says_why_when_it_cannot(tmp_path):
    env = tmp_path / "env.exr"
    write_image(env, load_environment("sky", 90))
    for method in ("rings", "latlong"):
        result = run_station(
            [
                "lights",
                "--env",
                str(env),
                "--method",
                method,
                "--count",
                "64",
                "--out",
                str(tmp_path / "l.json"),
            ]
        )
        assert result.returncode == 0, result.stderr
        assert result.stdout.startswith(f"64 lights by {method}") and "96×48 irradiance map" in result.stdout
    too_many = run_station(
        ["lights", "--env", str(env), "--count", "20000", "--out", str(tmp_path / "l.json")]
    )
    assert too_many.returncode == 2 and "at most 16200" in too_many.stderr
