"""``kernels/relight.cl`` on the OpenCL platform in use (PoCL here) against the float64 ``phong``.

Stated tolerance: each relit pixel within 1e-4 of the reference, relative (plus 1e-6 of the
image's peak for pixels near black), the irradiance-map diffuse path included. Measured:
under 2e-6 of the peak on every path. At
n = 1e4 the point-light lobe is limited by float32 R·V (an ulp of 6e-8 times n), so it is
held to 1e-3 there.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import station.kernels
from station.core.envmap import latlong_directions, latlong_solid_angles
from station.core.imageio import read_image, write_image
from station.core.lightset import LightSet
from station.core.material import Material
from station.drivers.environments import load_environment
from station.drivers.fake_subject import FakeSubject
from station.kernels.relight import DIFFUSE_TERMS, SPECULAR_TERMS, power_chain
from station.lighting.irradiance import IrradiancePrefilter
from station.lighting.sampling import median_cut
from station.lighting.sh9 import sh9_coefficients
from station.lighting.specular import PhongPrefilter
from station.report.accuracy import nrmse
from station.subject.normals import NormalsSettings, NormalsStage
from station.subject.phong import DIFFUSE_PATHS, ORTHOGRAPHIC_VIEW, SPECULAR_PATHS
from station.subject.phong_opencl import OpenClPhong
from station.subject.relight import RelightSettings, RelightStage
from tests.conftest import run_station

ENV = load_environment("sky", 180)
SOLID = latlong_solid_angles(360, 180)
LIGHTS = LightSet(
    *median_cut(ENV, SOLID, 144), ambient_rgb=np.array([0.01, 0.02, 0.03]), sh9=sh9_coefficients(ENV, SOLID)
)
# With the irradiance map too, for the irradiance diffuse path (DIFFUSE 3).
MAPPED = replace(LIGHTS, irradiance=IrradiancePrefilter()(ENV))
ROTATION = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
FRAME = FakeSubject(motion=False).read()
NORMALS = NormalsStage(NormalsSettings("four", backend="numpy"))(FRAME)


def _both(material: Material, lights: LightSet, diffuse: str, specular: bool, view: str = "perspective"):
    specular_map = PhongPrefilter(material.shininess)(ENV) if specular else None
    kernel = RelightStage(material, RelightSettings(backend="opencl", diffuse=diffuse, view=view), ROTATION)(
        FRAME, NORMALS, lights, specular_map
    )
    reference = RelightStage(
        material, RelightSettings(backend="numpy", diffuse=diffuse, view=view), ROTATION
    )(FRAME, NORMALS, lights, specular_map)
    return kernel.linear_rgb, reference.linear_rgb


def _assert_close(kernel, reference, rtol=1e-4):
    np.testing.assert_allclose(kernel, reference, rtol=rtol, atol=1e-6 * np.abs(reference).max())


@pytest.mark.parametrize(
    "diffuse, prefiltered",
    [("lights", False), ("lights", True), ("sh9", True), ("irradiance", True), ("irradiance", False)],
)
@pytest.mark.parametrize("shininess", [0.0, 1.0, 20.0, 7.5])
def test_every_path_matches_the_reference(diffuse, prefiltered, shininess):
    """The irradiance path too: the float32 bilinear lookup (polynomial atan2) within the same
    1e-4 of the float64 numpy lookup."""
    material = Material(ka=0.5, kd=0.3, ks=0.4, shininess=shininess, attenuation_k=2.0)
    _assert_close(*_both(material, MAPPED, diffuse, prefiltered))


def test_the_irradiance_path_compiles_its_term_in_and_a_set_without_a_map_takes_the_lights():
    matte = Material(ks=0.0)
    for lights, term in ((MAPPED, 3), (LIGHTS, 1)):
        stage = RelightStage(matte, RelightSettings(backend="opencl", diffuse="irradiance"), ROTATION)
        kernel = stage(FRAME, NORMALS, lights).linear_rgb
        reference = RelightStage(matte, RelightSettings(backend="numpy", diffuse="irradiance"), ROTATION)
        _assert_close(kernel, reference(FRAME, NORMALS, lights).linear_rgb)
        options = next(iter(stage._kernels.values())).kernel.options
        assert f"-DDIFFUSE={term}" in options and "-DSPECULAR=0" in options


@pytest.mark.stability
@pytest.mark.parametrize("prefiltered", [False, True])
def test_huge_exponents_stay_finite_and_close(prefiltered):
    kernel, reference = _both(Material(ks=1.0, shininess=1e4), LIGHTS, "lights", prefiltered)
    assert np.all(np.isfinite(kernel))
    _assert_close(kernel, reference, rtol=1e-3 if not prefiltered else 1e-4)


@pytest.mark.parametrize("prefiltered", [False, True])
def test_orthographic_view_compiles_the_view_planes_out_and_matches_its_reference(prefiltered):
    material = Material(ks=0.5, shininess=20.0)
    kernel, reference = _both(material, LIGHTS, "lights", prefiltered, view="orthographic")
    _assert_close(kernel, reference)
    perspective = _both(material, LIGHTS, "lights", prefiltered)[1]
    assert not np.allclose(reference, perspective, rtol=1e-3)  # V really is one vector now
    assert nrmse(reference, perspective) < 0.05  # ... and the right one: the subject is far away
    points = NORMALS.points_m[NORMALS.valid]
    mean_view = -np.mean(points / np.linalg.norm(points, axis=-1, keepdims=True), axis=0)
    assert np.degrees(np.arccos(mean_view @ ORTHOGRAPHIC_VIEW / np.linalg.norm(mean_view))) < 10  # not 180
    stage = RelightStage(material, RelightSettings(backend="opencl", view="orthographic"), ROTATION)
    stage(FRAME, NORMALS, LIGHTS)
    kernel_object = next(iter(stage._kernels.values()))
    assert "-DVIEW=0" in kernel_object.kernel.options and not kernel_object.uses_view


def test_matte_scenes_compile_the_specular_term_out():
    stage = RelightStage(Material(ks=0.0), RelightSettings(backend="opencl"), ROTATION)
    kernel = stage(FRAME, NORMALS, LIGHTS).linear_rgb
    _assert_close(
        kernel,
        RelightStage(Material(ks=0.0), RelightSettings(backend="numpy"), ROTATION)(
            FRAME, NORMALS, LIGHTS
        ).linear_rgb,
    )
    options = next(iter(stage._kernels.values())).kernel.options
    assert "-DSPECULAR=0" in options and "-DDIFFUSE=1" in options


@pytest.mark.stability
def test_no_lights_and_all_lights_culled_give_the_ambient_term():
    none = LightSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), ambient_rgb=np.full(3, 0.05))
    kernel, reference = _both(Material(), none, "lights", False)
    _assert_close(kernel, reference)
    texture = FRAME.texture_rgb[NORMALS.valid]
    np.testing.assert_allclose(kernel[NORMALS.valid], texture * np.pi * 0.05, rtol=1e-5)


@pytest.mark.stability
def test_grazing_lights_add_nothing_behind_the_surface():
    # Lights exactly along the view's normal plane and behind it: N·L ≤ 0 for a front-facing plane.
    grazing = LightSet(
        np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]), np.ones((3, 3)), np.ones(3)
    )
    kernel, reference = _both(Material(ka=0.0, ks=1.0, shininess=5.0), grazing, "lights", False)
    assert np.all(np.isfinite(kernel))
    _assert_close(kernel, reference)


def test_station_relight_writes_linear_exr_and_preview(tmp_path):
    env = tmp_path / "env.exr"
    write_image(env, ENV.astype(np.float32))
    lights = tmp_path / "lights.json"
    assert (
        run_station(
            ["lights", "--env", str(env), "--method", "median-cut", "--count", "64", "--out", str(lights)]
        ).returncode
        == 0
    )
    subject = "fake://subject?width=128&height=128&motion=0"
    outs = {}
    for backend in ("opencl", "numpy"):
        out = tmp_path / f"relit-{backend}.exr"
        argv = [
            "relight",
            "--subject",
            subject,
            "--lights",
            str(lights),
            "--env",
            str(env),
            "--backend",
            backend,
        ]
        result = run_station([*argv, "--out", str(out)])
        assert result.returncode == 0, result.stderr
        assert read_image(out.with_suffix(".png")).dtype == np.uint8
        outs[backend] = read_image(out)
    np.testing.assert_allclose(outs["opencl"], outs["numpy"], rtol=1e-4, atol=1e-6 * outs["numpy"].max())
    missing = run_station(
        ["relight", "--subject", subject, "--lights", str(lights), "--out", str(tmp_path / "x.exr")]
    )
    assert missing.returncode == 2 and "needs --env" in missing.stderr


@pytest.mark.stability
def test_float32_sums_over_every_texel_stay_within_1e_4():
    """The all-pixel reference as a light set (100 352 lights, a sun 1e4× the sky): the kernel's
    blocked float32 sums against float64 (one running float32 sum was 2.3e-4 off; 1.3e-6 now)."""
    env = load_environment("sky", 224)
    height, width = env.shape[:2]
    solid = latlong_solid_angles(width, height)
    every = LightSet(
        latlong_directions(width, height).reshape(-1, 3),
        (env.astype(np.float64) * solid[..., None]).reshape(-1, 3),
        solid.reshape(-1),
    )
    frame = FakeSubject(width=64, height=64, motion=False).read()
    normals = NormalsStage(NormalsSettings("four", backend="numpy"))(frame)
    material = Material(ks=0.05, shininess=20.0)
    kernel = RelightStage(material, RelightSettings(backend="opencl"))(frame, normals, every).linear_rgb
    reference = RelightStage(material, RelightSettings(backend="numpy"))(frame, normals, every).linear_rgb
    np.testing.assert_allclose(kernel[normals.valid], reference[normals.valid], rtol=1e-4)


def test_a_map_of_another_height_than_the_kernel_was_built_for_is_refused():
    specular_map = PhongPrefilter(20.0)(ENV)
    rows = specular_map.radiance.shape[0]
    kernel = OpenClPhong(Material(), diffuse="lights", specular="prefiltered", map_height=rows + 1)
    n = NORMALS.normals[NORMALS.valid]
    with pytest.raises(ValueError, match=f"{rows + 1}-row map, not {rows}"):
        kernel(n, -n, FRAME.texture_rgb[NORMALS.valid], LIGHTS, ROTATION, specular_map)


def test_the_kernel_knows_every_path_by_the_registries_names():
    """One vocabulary: the names the settings, the CLI and the report use are the kernel's own."""
    assert set(DIFFUSE_PATHS) <= set(DIFFUSE_TERMS) and set(SPECULAR_PATHS) <= set(SPECULAR_TERMS)


def _evaluate_power_chain(source: str, x: float) -> tuple[float, int]:
    """The generated lobe_power run line by line in Python: its value at x and its multiplies."""
    values = {"x": x}
    multiplies = 0
    for line in source.splitlines():
        line = line.strip()
        if line.startswith("const vf "):
            name, product = line.removeprefix("const vf ").rstrip(";").split(" = ")
            left, right = product.split(" * ")
            values[name] = values[left] * values[right]
            multiplies += 1
        elif line.startswith("return "):
            result = line.removeprefix("return ").rstrip(";")
            return (1.0 if result == "(vf)(1.0f)" else values[result]), multiplies
    raise AssertionError("the generated power has no return")


@pytest.mark.parametrize("exponent", [0, 1, 2, 3, 7, 20, 64, 255, 1000, 10000])
def test_the_generated_power_is_straight_line_code_equal_to_the_power(exponent):
    source = power_chain(exponent)
    assert "for" not in source and "while" not in source and "if" not in source
    value, multiplies = _evaluate_power_chain(source, 1.0001)
    assert value == pytest.approx(1.0001**exponent, rel=1e-9)
    assert multiplies <= 2 * max(exponent.bit_length() - 1, 0)


def test_an_integer_exponent_builds_the_unrolled_power_and_no_loop():
    """The source PoCL compiles (prelude, generated code, relight.cl) holds the unrolled chain
    for n = 20 and no loop over the exponent's bits; a non-integer n takes powr."""
    kernel = OpenClPhong(Material(shininess=20.0), diffuse="lights", specular="lights").kernel
    assert kernel.generated == power_chain(20)
    assert "const vf x20 = x10 * x10;" in kernel.generated
    relight_cl = (Path(station.kernels.__file__).parent / "relight.cl").read_text()
    assert "e >>= 1" not in relight_cl and "powr(x, (vf)(SHININESS))" in relight_cl
    assert OpenClPhong(Material(shininess=20.5), diffuse="lights", specular="lights").kernel.generated == ""
