"""The products the stages hand each other refuse values that cannot be where they are made."""

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.products import EnvironmentMap


def _env(radiance: np.ndarray) -> EnvironmentMap:
    height, width = radiance.shape[:2]
    return EnvironmentMap(radiance, np.ones((height, width), bool), latlong_solid_angles(width, height), 0)


@pytest.mark.parametrize(
    "value, message",
    [(-1.0, "negative radiance \\(down to -1\\)"), (np.nan, "NaN or inf"), (np.inf, "NaN or inf")],
)
def test_an_environment_of_radiance_that_cannot_be_is_refused(value, message):
    radiance = np.ones((8, 16, 3), np.float32)
    radiance[3, 5, 1] = value
    with pytest.raises(StationError, match=message):
        _env(radiance)


def test_an_environment_that_is_not_a_latlong_map_is_refused():
    with pytest.raises(StationError, match="RGB lat-long map"):
        _env(np.ones((8, 8, 3), np.float32))
    with pytest.raises(StationError, match="mask and solid angles"):
        EnvironmentMap(np.ones((8, 16, 3), np.float32), np.ones((4, 8), bool), latlong_solid_angles(16, 8), 0)


def test_a_black_environment_is_valid():
    assert _env(np.zeros((8, 16, 3), np.float32)).radiance.max() == 0
