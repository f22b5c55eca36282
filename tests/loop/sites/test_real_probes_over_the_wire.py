"""The lighting message on the real CC0 probes (``../shared/data/probes``) and the fakes: what
float16 transport and Site B's own prefiltering cost in accuracy, against the float32 maps
Site A made.

Measured (8 real probes + 2 fakes at 360×180, 2000 random normals and reflections): float16
maps moved the irradiance map's lookups by at most 1.4·10⁻⁴ nRMSE and the n = 20 specular
lobe's by 1.6·10⁻⁴, against 1.6·10⁻³ for the irradiance map's own lookup error; an ``env``
payload completed at Site B from the float16 environment was at most 0.6·10⁻⁴ and 1.3·10⁻⁴ from
Site A's float32 maps (the prefilter averages the rounding away).
"""

import numpy as np
import pytest

from station.core.checkout import SHARED_DATA
from station.core.envmap import latlong_solid_angles, sample_latlong
from station.core.lighting_decode import decode
from station.core.lighting_message import Origin, encode_lighting
from station.core.material import Material
from station.core.products import EnvironmentMap, Lighting
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.specular import PhongPrefilter
from station.loop.settings import Settings
from station.loop.sites.remote_worker import LightingCompletion
from station.report.accuracy import evaluation_maps, nrmse, unit_vectors

DIRECTIONS = unit_vectors(2000, seed=3)
LIMIT = 1e-3
"""The most float16 transport may move a map's lookups (nRMSE): well under the 0.16% of the
irradiance map's own lookup error, so the wire never costs more than the method."""


@pytest.fixture(scope="module")
def lightings() -> dict[str, Lighting]:
    if not (SHARED_DATA / "probes").is_dir():
        pytest.skip(f"shared real data not present at {SHARED_DATA / 'probes'}")
    material = Material()
    stage = LightsStage(LightsSettings(), material, irradiance=True)
    prefilter = PhongPrefilter(material.shininess)
    made = {}
    for name, radiance in evaluation_maps(180, SHARED_DATA / "probes").items():
        env = EnvironmentMap(radiance, np.ones((180, 360), bool), latlong_solid_angles(360, 180), 1)
        made[name] = Lighting(None, env, stage(env), prefilter(env.radiance, 1))
    return made


def _received(lighting: Lighting, payload: str) -> Lighting:
    origin = Origin("site-a", "s", 1, 0.0)
    return decode(encode_lighting(lighting, origin, payload=payload)).lighting


def _lookups(lighting: Lighting) -> tuple[np.ndarray, np.ndarray]:
    assert lighting.lights.irradiance is not None and lighting.specular is not None
    return (
        sample_latlong(lighting.lights.irradiance, DIRECTIONS),
        lighting.specular.lobe_integral(DIRECTIONS),
    )


def test_float16_maps_move_every_real_probe_by_less_than_the_method_error(lightings):
    for name, lighting in lightings.items():
        received = _received(lighting, "maps")
        for sent, got in zip(_lookups(lighting), _lookups(received), strict=True):
            assert nrmse(got, sent) <= LIMIT, name
        assert np.array_equal(received.lights.power_rgb, lighting.lights.power_rgb)  # lights: exact


def test_an_env_payload_completed_at_site_b_matches_site_a_maps(lightings):
    complete = LightingCompletion(Settings())
    for name, lighting in lightings.items():
        received = _received(lighting, "env")
        assert received.specular is None and received.lights.irradiance is None
        completed = complete(received)
        for sent, got in zip(_lookups(lighting), _lookups(completed), strict=True):
            assert nrmse(got, sent) <= LIMIT, name
