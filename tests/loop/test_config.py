"""Config files: every key is checked before anything runs."""

import dataclasses

import pytest

from station.core.errors import StationError
from station.loop.config import describe, load_config
from station.loop.settings import Settings


def test_a_good_config_fills_the_settings(tmp_path):
    path = tmp_path / "station.toml"
    path.write_text(
        '[run]\ncamera = "fake://mirrorball"\nframes = 3\nwall = ["null:"]\n'
        "[lights]\ncount = 64\ncull_threshold = 0\nreuse_threshold = 0.05\n"
        '[relight]\ndiffuse = "sh9"\nspecular = "lights"\n'
        "[material]\nks = 0\nshininess = 50\n[normals]\nedge_threshold = 0.1\n[envmap]\nsupersample = 1\n"
    )
    settings = load_config(path)
    assert settings.run.frames == 3 and settings.run.wall == ("null:",)
    assert settings.lights.count == 64 and settings.material.ks == 0.0 and settings.material.shininess == 50
    assert settings.normals.edge_threshold == 0.1 and settings.envmap.supersample == 1
    assert (settings.relight.diffuse, settings.relight.specular) == ("sh9", "lights")
    assert (settings.lights.cull_threshold, settings.lights.reuse_threshold) == (0.0, 0.05)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[run\n", "not valid TOML"),
        ("[lamps]\ncount = 3\n", "unknown section \\[lamps\\]"),
        ("[lights]\nnumber = 3\n", "has no key 'number'"),
        ('[lights]\ncount = "many"\n', "count = 'many' should be int"),
        ("[run]\nframes = true\n", "frames = True should be int"),
        ("lights = 3\n", "must be a \\[section\\] table"),
    ],
)
def test_bad_configs_are_refused_with_the_key_named(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(StationError, match=message):
        load_config(path)


def test_missing_config_file(tmp_path):
    with pytest.raises(StationError, match="does not exist"):
        load_config(tmp_path / "none.toml")


def test_bad_material_values_are_refused(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text("[material]\nks = -1\n")
    with pytest.raises(StationError, match="ks=-1"):
        load_config(path)


def test_the_help_lists_every_section_with_the_settings_defaults():
    text = describe()
    assert "[lights] method = 'median-cut', count = 128" in text and "[relight] backend = 'opencl'" in text
    assert text.count("\n") == len(dataclasses.fields(Settings)) - 1
