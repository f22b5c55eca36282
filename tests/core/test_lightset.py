"""The light set refuses values that cannot be, where it is made and where it is loaded; an empty
set is valid (ambient only) and survives its JSON file."""

import json

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.lightset import MAX_LIGHTS, UNIT_TOLERANCE, LightSet

UP = np.array([[0.0, 1.0, 0.0], [0.6, 0.0, 0.8]])


def _set(**change) -> LightSet:
    fields = {"directions": UP, "power_rgb": np.ones((2, 3)), "solid_angle_sr": np.ones(2)}
    return LightSet(**{**fields, **change})


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"power_rgb": np.array([[1.0, -0.5, 1.0], [1.0, 1.0, 1.0]])},
            "powers must be finite and not negative",
        ),
        ({"power_rgb": np.array([[1.0, np.nan, 1.0], [1.0, 1.0, 1.0]])}, "powers must be finite"),
        ({"ambient_rgb": np.array([0.1, -0.1, 0.1])}, "ambient radiance must be finite and not negative"),
        ({"solid_angle_sr": np.array([1.0, np.inf])}, "solid angles must be finite"),
        ({"directions": np.array([[0.0, 0.0, 0.0], [0.6, 0.0, 0.8]])}, "must be unit vectors"),
        ({"directions": np.array([[0.0, 2.0, 0.0], [0.6, 0.0, 0.8]])}, "must be unit vectors"),
        ({"directions": np.array([[0.0, np.nan, 0.0], [0.6, 0.0, 0.8]])}, "must be unit vectors"),
        ({"power_rgb": np.ones((3, 3))}, "not 2 directions, 3 powers and 2 solid angles"),
        ({"solid_angle_sr": np.ones(1)}, "not 2 directions, 2 powers and 1 solid angles"),
        ({"directions": np.ones((2, 2))}, "directions must be rows of three"),
        ({"ambient_rgb": np.ones(2)}, "ambient radiance is r,g,b"),
        ({"sh9": np.ones((4, 3))}, "SH9 coefficients must be 9×3"),
        (
            {"irradiance": np.full((2, 4, 3), -1.0, np.float32)},
            "irradiance map must be a finite, non-negative",
        ),
    ],
)
def test_a_light_set_of_values_that_cannot_be_is_refused(change, message):
    with pytest.raises(StationError, match=message):
        _set(**change)


def test_directions_near_unit_length_are_normalised():
    near = UP * (1.0 + 0.5 * UNIT_TOLERANCE)
    lights = _set(directions=near)
    np.testing.assert_allclose(np.linalg.norm(lights.directions, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(lights.directions, UP, atol=1e-15)


def test_an_empty_light_set_is_valid_and_survives_its_file(tmp_path):
    empty = LightSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), ambient_rgb=np.full(3, 0.25))
    empty.save(tmp_path / "l.json")
    assert json.loads((tmp_path / "l.json").read_text())["directions"] == []
    loaded = LightSet.load(tmp_path / "l.json")
    assert loaded.count == 0 and loaded.directions.shape == (0, 3) and loaded.power_rgb.shape == (0, 3)
    np.testing.assert_array_equal(loaded.ambient_rgb, [0.25, 0.25, 0.25])


def _write(path, **fields) -> None:
    data = {"directions": UP.tolist(), "power_rgb": [[1.0] * 3] * 2, "solid_angle_sr": [1.0, 1.0]}
    data.update(ambient_rgb=[0.0, 0.0, 0.0], **fields)
    path.write_text(json.dumps({"format": "station-lights", "version": 1, **data}))


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"power_rgb": [[1.0, -1.0, 1.0], [1.0, 1.0, 1.0]]}, "powers must be finite and not negative"),
        ({"directions": [[0.0, 0.0, 0.0], [0.6, 0.0, 0.8]]}, "must be unit vectors"),
        ({"solid_angle_sr": [1.0]}, "2 directions, 2 powers and 1 solid angles"),
        ({"directions": [[0.0, 1.0], [1.0, 0.0]]}, "directions must be rows of three"),
    ],
)
def test_a_light_set_file_of_values_that_cannot_be_is_refused_naming_it(tmp_path, fields, message):
    _write(tmp_path / "l.json", **fields)
    with pytest.raises(StationError, match=message) as refused:
        LightSet.load(tmp_path / "l.json")
    assert str(tmp_path / "l.json") in str(refused.value)


def test_a_light_set_file_of_too_many_lights_is_refused_unless_allowed(tmp_path):
    count = 5
    directions = np.tile([[0.0, 1.0, 0.0]], (count, 1)).tolist()
    _write(
        tmp_path / "l.json",
        directions=directions,
        power_rgb=[[1.0] * 3] * count,
        solid_angle_sr=[1.0] * count,
    )
    with pytest.raises(StationError, match="holds 5 lights, more than the 4 allowed"):
        LightSet.load(tmp_path / "l.json", max_lights=4)
    assert LightSet.load(tmp_path / "l.json", max_lights=5).count == 5
    assert LightSet.load(tmp_path / "l.json").count == 5 <= MAX_LIGHTS


def test_a_light_set_file_too_large_for_its_lights_is_refused_before_it_is_parsed(tmp_path):
    """3·10⁶ lights took 5.8 s and 1.6 GB to parse before the count refused them."""
    from station.core.lightset import BYTES_PER_LIGHT, FIXED_BYTES

    path = tmp_path / "huge.json"
    path.write_bytes(b"[" * (FIXED_BYTES + 10 * BYTES_PER_LIGHT + 1))  # not even JSON: never parsed
    with pytest.raises(StationError, match="more than 10 lights can take"):
        LightSet.load(path, max_lights=10)
