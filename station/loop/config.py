"""Options from a TOML file (``--config``), checked against one schema before anything runs.

Sections and keys (every key optional)::

    [run]      camera, subject (URIs), wall (list of wall URIs), frames, calib (path),
               exposures_s (list of seconds), lighting_interval_s
    [envmap]   width, height, supersample (taps per texel side; 1 is fastest)
    [lights]   method, count, cull_threshold, diffuse (lights|sh9),
               specular (prefiltered|lights), reuse_threshold
    [normals]  method (four|eight|adaptive|smoothed), edge_threshold, backend (opencl|numpy)
    [material] ka, kd, ks, shininess, attenuation_k
    [relight]  backend (opencl|numpy), view (perspective|orthographic)
    [kernels]  device (as STATION_CL_DEVICE, which wins when both are set)

Command-line options override the file.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from station.core.errors import StationError
from station.core.material import Material
from station.loop.pipeline import PipelineSettings

__all__ = ["SCHEMA", "load_config", "pipeline_settings"]

SCHEMA: dict[str, dict[str, type | tuple[type, ...]]] = {
    "run": {
        "camera": str,
        "subject": str,
        "wall": list,
        "frames": int,
        "calib": str,
        "exposures_s": list,
        "lighting_interval_s": (int, float),
    },
    "envmap": {"width": int, "height": int, "supersample": int},
    "lights": {
        "method": str,
        "count": int,
        "cull_threshold": (int, float),
        "diffuse": str,
        "specular": str,
        "reuse_threshold": (int, float),
    },
    "normals": {"method": str, "edge_threshold": (int, float), "backend": str},
    "material": {name: (int, float) for name in ("ka", "kd", "ks", "shininess", "attenuation_k")},
    "relight": {"backend": str, "view": str},
    "kernels": {"device": str},
}


def load_config(path: str | Path | None) -> dict[str, dict[str, Any]]:
    """The validated config as ``{section: {key: value}}``; empty sections when ``path`` is None."""
    config: dict[str, dict[str, Any]] = {section: {} for section in SCHEMA}
    if path is None:
        return config
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StationError(f"config file {path} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StationError(f"config file {path} is not valid TOML ({exc})") from None
    for section, values in data.items():
        if section not in SCHEMA:
            raise StationError(f"config file {path}: unknown section [{section}]; known: {', '.join(SCHEMA)}")
        if not isinstance(values, dict):
            raise StationError(f"config file {path}: {section} must be a [section] table")
        for key, value in values.items():
            expected = SCHEMA[section].get(key)
            if expected is None:
                known = ", ".join(SCHEMA[section])
                raise StationError(f"config file {path}: [{section}] has no key {key!r}; known: {known}")
            if isinstance(value, bool) or not isinstance(value, expected):
                kinds = expected if isinstance(expected, tuple) else (expected,)
                wanted = " or ".join(k.__name__ for k in kinds)
                raise StationError(f"config file {path}: [{section}] {key} = {value!r} should be {wanted}")
            config[section][key] = value
    return config


def pipeline_settings(config: dict[str, dict[str, Any]]) -> PipelineSettings:
    """Stage settings from a loaded config, defaults where it is silent."""
    defaults = PipelineSettings()
    env, lights, normals = config["envmap"], config["lights"], config["normals"]
    return PipelineSettings(
        env_width=env.get("width", defaults.env_width),
        env_height=env.get("height", defaults.env_height),
        env_supersample=env.get("supersample", defaults.env_supersample),
        light_method=lights.get("method", defaults.light_method),
        light_count=lights.get("count", defaults.light_count),
        cull_threshold=float(lights.get("cull_threshold", defaults.cull_threshold)),
        diffuse=lights.get("diffuse", defaults.diffuse),
        specular=lights.get("specular", defaults.specular),
        reuse_threshold=float(lights.get("reuse_threshold", defaults.reuse_threshold)),
        normal_method=normals.get("method", defaults.normal_method),
        edge_threshold=float(normals.get("edge_threshold", defaults.edge_threshold)),
        normal_backend=normals.get("backend", defaults.normal_backend),
        relight_backend=config["relight"].get("backend", defaults.relight_backend),
        view=config["relight"].get("view", defaults.view),
        material=Material(**{k: float(v) for k, v in config["material"].items()}),
    )
