"""Config files: every key is checked before anything runs."""

import dataclasses
import tomllib

import pytest

from station.core.errors import StationError
from station.lighting.lights import LightsSettings
from station.loop.config import describe, example, load_config, settings_from
from station.loop.settings import RunSettings, Settings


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


def test_the_example_holds_every_key_and_reads_back_to_its_settings():
    text = example()
    assert settings_from(tomllib.loads(text)) == Settings()
    for section in dataclasses.fields(Settings):
        assert f"\n[{section.name}]  # " in text
        for key in dataclasses.fields(getattr(Settings(), section.name)):
            assert f"\n{key.name} = " in text or f"\n# {key.name} = …  (unset; " in text, key.name
    changed = Settings(
        lights=LightsSettings(method="rings", count=64), run=RunSettings(frames=3, wall=("a:",))
    )
    assert settings_from(tomllib.loads(example(changed))) == changed


def test_each_key_has_its_fields_first_sentence_and_choices_by_name():
    text = example()
    assert '# One of "latlong" | "rings" | "median-cut" | "variance-min".\nmethod = "median-cut"' in text
    assert (
        "# A neighbour whose depth differs by more than this fraction of the pixel's is not used.\n" in text
    )
    assert all(len(line) < 200 for line in text.splitlines())
