"""The report's sweeps: for every approximation knob, its error against a high-accuracy
reference and its run time (the median of repeats, on the OpenCL device the run selected).

Each sweep returns a :class:`Table`. Errors are nRMSE (:func:`station.report.accuracy.nrmse`) on
the relit image against the all-texel float64 render of :class:`~station.report.scene.Scene`,
unless a table says otherwise; times are measured at the loop's size (512², 360×180 maps
for the loop's own stages).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from station.core.calibration import NoiseModel
from station.core.checkout import DEMO_FIXTURE, SHARED_DATA
from station.core.frames import Bracket
from station.core.imageio import read_image
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.timing import median_ms
from station.drivers.environments import load_environment
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.drivers.files import FilesCamera
from station.drivers.fixture import Fixture
from station.drivers.replay import ReplayCamera, ReplaySubject
from station.drivers.sources import open_camera
from station.hdr.merge import merge_reference
from station.hdr.response import (
    RESPONSE_METHODS,
    cross_exposure_consistency,
    opencv_response,
    recover_response,
)
from station.kernels.relight import RelightKernel
from station.lighting.culling import cull_lights
from station.lighting.lights import SAMPLERS, LightsStage
from station.lighting.specular import PhongPrefilter
from station.loop.pipeline import Lighting, Pipeline, PipelineSettings
from station.report.accuracy import PROBES, angle_deg, nrmse, subject_interior
from station.report.scene import TERMS, Pixels, Scene
from station.subject.normals import NORMAL_METHODS, NormalsStage
from station.subject.relight import phong
from station.subject.tonemap import auto_exposure, tonemap_srgb8

__all__ = ["SWEEPS", "Table"]

FIXTURE = DEMO_FIXTURE
MEMORIAL = SHARED_DATA / "memorial"
PLASTIC = Material(ks=0.05, shininess=20.0)
"""The loop's default material: the sweeps' material unless one says otherwise."""


@dataclass
class Table:
    """One sweep's rows (dicts of the same keys), what it measured, and the plot it wants."""

    name: str
    title: str
    note: str
    rows: list[dict] = field(default_factory=list)
    plot: tuple[str, str, str] | None = None
    """(x column, y column, series column) for an error-against-time plot."""


@dataclass(frozen=True)
class Budget:
    """How much a sweep may measure: the quick report for CI, the full one here."""

    quick: bool
    repeats: int

    @property
    def counts(self) -> tuple[int, ...]:
        return (16, 64) if self.quick else (16, 32, 64, 128, 256)


class _Timing:
    """The OpenCL relight time of a light set at the loop's 512² (kernel call, median of repeats),
    on the fake subject at that size (``frame``, its ``pixels``), which every timed sweep shares."""

    def __init__(self, budget: Budget) -> None:
        frame = self.frame = FakeSubject(motion=False).read()
        normals = NormalsStage("four")(frame)
        self.pixels = Pixels.of(frame, normals.normals, normals.valid)
        self.budget = budget
        self._kernels: dict[tuple, RelightKernel] = {}

    def relight_ms(
        self,
        lights: LightSet,
        material: Material,
        specular: str = "lights",
        diffuse: str = "lights",
        specular_map=None,
    ) -> float:
        key = (material, specular, diffuse, 0 if specular_map is None else specular_map.radiance.shape[0])
        if key not in self._kernels:
            self._kernels[key] = RelightKernel(
                material, diffuse=diffuse, specular=specular, texture=True, map_height=key[3]
            )
        kernel, p = self._kernels[key], self.pixels
        return median_ms(
            lambda: kernel(p.normals, p.views, p.albedo, lights, np.eye(3), specular_map), self.budget.repeats
        )


def _errors(scene: Scene, lights: LightSet, material: Material, **paths) -> dict[str, float]:
    """nRMSE per term; a term the material leaves out (a zero reference) is not reported."""
    estimate, truth = scene.render(lights, material, **paths), scene.reference(material)
    return {f"error_{term}": nrmse(estimate[term], truth[term]) for term in TERMS if np.any(truth[term])}


def lights_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "lights",
        "Lights: sampler × N",
        "Relit-image nRMSE (diffuse, specular, total) of N point lights for both terms, k_s = 0.05, "
        "n = 20, against the all-texel render; ms: sampling the map (numpy) and relighting 512² "
        "with them (OpenCL kernel call).",
        plot=("relight_ms", "error_total", "sampler"),
    )
    for sampler in SAMPLERS:
        for count in budget.counts:
            stage = LightsStage(sampler, count)
            sample_ms = median_ms(lambda s=stage: s(scene.env), budget.repeats)
            lights = stage(scene.env)
            table.rows.append(
                {
                    "sampler": sampler,
                    "count": lights.count,
                    **_errors(scene, lights, PLASTIC),
                    "sample_ms": sample_ms,
                    "relight_ms": timing.relight_ms(lights, PLASTIC),
                }
            )
    return table


def specular_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "specular",
        "Specular path: 128 point lights against the prefiltered map",
        "Specular-term nRMSE (k_s = 0.5) against the all-texel render; ms: building the map "
        "(once per probe) and relighting 512² (diffuse from the same 128 median-cut lights).",
        plot=("relight_ms", "error_specular", "path"),
    )
    lights = LightsStage("median-cut", 128)(scene.env)
    height, width = scene.env.solid_angle_sr.shape
    for shininess in (10.0, 50.0, 200.0):
        material = Material(ks=0.5, shininess=shininess)
        prefilter = PhongPrefilter(shininess, width, height)
        build_ms = median_ms(
            lambda p=prefilter: p(scene.env.radiance, scene.env.sequence + 1), budget.repeats
        )
        specular_map = prefilter(scene.env.radiance, scene.env.sequence)
        for path, extra in (("points", {}), ("prefiltered", {"specular_map": specular_map})):
            kernel_path = "lights" if path == "points" else "prefiltered"
            table.rows.append(
                {
                    "n": shininess,
                    "path": path,
                    **_errors(scene, lights, material, **extra),
                    "build_ms": build_ms if path == "prefiltered" else 0.0,
                    "relight_ms": timing.relight_ms(
                        lights, material, kernel_path, specular_map=extra.get("specular_map")
                    ),
                }
            )
    return table


def sh9_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "sh9",
        "Diffuse: SH9 against point lights",
        "Diffuse-term nRMSE (matte, k_s = 0) against the all-texel render; ms: relighting 512².",
        plot=("relight_ms", "error_diffuse", "path"),
    )
    matte = Material(ks=0.0)
    for count in budget.counts:
        stage = LightsStage("median-cut", count, sh9=True)
        lights = stage(scene.env)
        table.rows.append(
            {
                "path": f"{count} lights",
                **_errors(scene, lights, matte),
                "relight_ms": timing.relight_ms(lights, matte),
            }
        )
    table.rows.append(
        {
            "path": "SH9",
            **_errors(scene, lights, matte, diffuse="sh9"),
            "relight_ms": timing.relight_ms(lights, matte, diffuse="sh9"),
        }
    )
    return table


def culling_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "culling",
        "Culling threshold",
        "128 median-cut lights for both terms (k_s = 0.05, n = 20), culled at each threshold "
        "with the dropped power folded into the ambient term: lights kept, total nRMSE, and the "
        "512² relight time saved against no culling.",
        plot=("relight_ms", "error_total", "material"),
    )
    sampled = LightsStage("median-cut", 128)(scene.env)
    base = timing.relight_ms(sampled, PLASTIC)
    for threshold in (0.0, 0.001, 0.003, 0.01, 0.03):
        kept = cull_lights(sampled, PLASTIC, threshold, point_specular=True)
        ms = timing.relight_ms(kept, PLASTIC)
        table.rows.append(
            {
                "material": "plastic",
                "threshold": threshold,
                "kept": kept.count,
                **_errors(scene, kept, PLASTIC),
                "relight_ms": ms,
                "saved_ms": base - ms,
            }
        )
    return table


def normals_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "normals",
        "Normals: stencil and smoothing, clean and noisy depth",
        "Mean angle (°) to the fake subject's analytic normals over its interior; ms per 512² "
        "frame, numpy (float64 reference) and OpenCL stage.",
        plot=("opencl_ms", "error_deg", "depth"),
    )
    for noise in (False, True):
        source = FakeSubject(noise=noise, motion=False)
        frame = source.read()
        inner = subject_interior(frame.mask, source.truth.part)
        for method in NORMAL_METHODS:
            numpy_stage, opencl_stage = NormalsStage(method), NormalsStage(method, backend="opencl")
            normals = opencl_stage(frame)
            good = inner & normals.valid
            table.rows.append(
                {
                    "depth": "noisy" if noise else "clean",
                    "method": method,
                    "error_deg": float(angle_deg(normals.normals[good], source.truth.normals[good]).mean()),
                    "numpy_ms": median_ms(lambda s=numpy_stage, f=frame: s(f), max(2, budget.repeats // 2)),
                    "opencl_ms": median_ms(lambda s=opencl_stage, f=frame: s(f), budget.repeats),
                }
            )
    return table


def precision_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "precision",
        "Precision: the float32 OpenCL kernel against the float64 reference",
        "The same lights and material through both; max relative difference (over pixels above "
        "1e-3 of the peak) and nRMSE, per path, at 512²; ms of each.",
    )
    p = timing.pixels
    height, width = scene.env.solid_angle_sr.shape
    specular_map = PhongPrefilter(PLASTIC.shininess, width, height)(scene.env.radiance, 0)
    lights = LightsStage("median-cut", 128, sh9=True)(scene.env)
    for name, diffuse, specular in (
        ("points", "lights", "lights"),
        ("points+map", "lights", "prefiltered"),
        ("SH9+map", "sh9", "prefiltered"),
    ):
        spec = specular_map if specular == "prefiltered" else None
        kernel = RelightKernel(
            PLASTIC,
            diffuse=diffuse,
            specular=specular,
            texture=True,
            map_height=specular_map.radiance.shape[0],
        )
        f32 = kernel(p.normals, p.views, p.albedo, lights, np.eye(3), spec).astype(np.float64)
        f64 = phong(
            p.normals, p.views, p.albedo, lights, PLASTIC, np.eye(3), specular_map=spec, diffuse=diffuse
        )
        big = np.abs(f64) > 1e-3 * np.abs(f64).max()
        table.rows.append(
            {
                "path": name,
                "max_rel": float(np.max(np.abs(f32 - f64)[big] / np.abs(f64)[big])),
                "nrmse": nrmse(f32, f64),
                "float32_ms": median_ms(
                    lambda k=kernel, s=spec: k(p.normals, p.views, p.albedo, lights, np.eye(3), s),
                    budget.repeats,
                ),
                "float64_ms": median_ms(
                    lambda s=spec, d=diffuse: phong(
                        p.normals, p.views, p.albedo, lights, PLASTIC, np.eye(3), specular_map=s, diffuse=d
                    ),
                    max(2, budget.repeats // 4),
                ),
            }
        )
    return table


def _radiance_error(radiance: np.ndarray, truth: np.ndarray, measured: np.ndarray) -> float:
    """Median relative error after the one global scale a recovered response leaves free."""
    r, t = radiance[measured].astype(np.float64), truth[measured].astype(np.float64)
    scale = np.median(t / np.maximum(r, 1e-30))
    return float(np.median(np.abs(r * scale - t) / t))


def merge_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "merge",
        "Merge: response method × exposures",
        "The fake 8-bit camera (200² probe, noisy), exposures 2 stops apart: the response fitted "
        "from the bracket by each method (and OpenCV's CalibrateDebevec + MergeDebevec), then "
        "merged; median relative radiance error against the true radiance over pixels measured "
        "in some frame; ms: fit plus merge.",
        plot=("ms", "error", "method"),
    )
    camera = FakeMirrorBallCamera(width=200, height=200, bits=8, env_height=128, supersample=1)
    truth = camera.truth.radiance
    for count in (2, 3, 5):
        exposures = tuple(1 / 30 / 4.0**k for k in reversed(range(count)))
        bracket = camera.capture_bracket(exposures)
        exact = merge_reference(bracket, camera.factory_calibration().response)
        measured = ~(exact.saturated | exact.dark).any(axis=-1) & camera.truth.ball_mask
        for method in RESPONSE_METHODS:

            def ours(m: str = method, b: Bracket = bracket) -> np.ndarray:
                fit = recover_response(b, m)
                return merge_reference(b, fit.response, NoiseModel()).radiance

            table.rows.append(_merge_row(f"{method}", count, ours, truth, measured, budget))

        def opencv(b: Bracket = bracket) -> np.ndarray:
            response = opencv_response(b, "debevec")
            images = [np.ascontiguousarray(f.pixels[..., ::-1]) for f in b.frames]
            times = np.array(b.exposures_s, np.float32)
            crf = response.table[:, None, ::-1].astype(np.float32)
            return cv2.createMergeDebevec().process(images, times, crf)[..., ::-1]

        table.rows.append(_merge_row("cv2 Debevec", count, opencv, truth, measured, budget))
    return table


def _merge_row(
    method: str, count: int, work: Callable[[], np.ndarray], truth, measured, budget: Budget
) -> dict:
    start = time.perf_counter()
    radiance = work()
    first_ms = (time.perf_counter() - start) * 1e3
    ms = first_ms if budget.quick else median_ms(work, max(1, budget.repeats // 4))
    return {
        "method": method,
        "exposures": count,
        "error": _radiance_error(radiance, truth, measured),
        "ms": ms,
    }


PRESETS = {
    "fast": PipelineSettings(
        env_width=180, env_height=90, env_supersample=1, light_count=32, diffuse="sh9", view="orthographic"
    ),
    "balanced": PipelineSettings(),
    "reference": PipelineSettings(
        env_width=720,
        env_height=360,
        env_supersample=3,
        light_method="variance-min",
        light_count=256,
        normal_method="eight",
        cull_threshold=0.0,
    ),
}
"""End-to-end presets; ``balanced`` is what ``station run`` uses (PipelineSettings' defaults)."""
DEFAULT_PRESET = "balanced"


def presets_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "presets",
        "Whole frame: end-to-end presets",
        "The whole chain from a bracket of the fake camera (10-bit, noisy, sky with a sun 1e4×) "
        "through merge, unwrap, lights and specular map, and from the subject's depth through "
        "normals and relight; error: nRMSE of the relit frame against the all-texel render of "
        "the camera's true environment with the subject's analytic normals, over every pixel and "
        "over the interior (off silhouettes and creases, where any stencil straddles a jump in "
        "the true normal and which every preset shares). frame_ms: normals, "
        "relight and tone map of a 512² frame; lighting_ms: one bracket's lighting (its own thread).",
        plot=("frame_ms", "error_interior", "preset"),
    )
    camera = FakeMirrorBallCamera(
        env_height=64 if budget.quick else 128, supersample=1 if budget.quick else 2
    )
    truth = Scene.fake(camera.truth.environment, 2 * scene.frame.intrinsics.width)
    interior = subject_interior(truth.frame.mask, truth.part)
    table.rows += _preset_rows(
        truth, interior, camera.capture_bracket(), camera.factory_calibration(), timing, budget
    )
    return table


def _preset_rows(
    truth: Scene, interior: np.ndarray, bracket: Bracket, calibration, timing: _Timing, budget: Budget
) -> list[dict]:
    """Each preset's whole-chain error on ``truth`` (from ``bracket`` and ``truth.frame``) and
    its times (the 512² frame of ``timing``)."""
    reference = truth.reference(PLASTIC)["total"]
    rows = []
    for name, settings in PRESETS.items():
        pipeline = Pipeline(calibration, dataclasses.replace(settings, reuse_threshold=0.0))
        lighting_ms = median_ms(lambda p=pipeline: p.light(bracket), max(1, budget.repeats // 4))
        lighting = pipeline.light(bracket)
        _, relit = pipeline.shade(truth.frame, lighting)
        estimate = relit.linear_rgb[truth.valid]
        both = relit.mask[truth.valid]
        inner = both & interior[truth.valid]
        exposure = auto_exposure(relit.linear_rgb, relit.mask)

        def frame(p: Pipeline = pipeline, e: float = exposure, light: Lighting = lighting) -> None:
            _, full = p.shade(timing.frame, light)
            tonemap_srgb8(full.linear_rgb, e)

        rows.append(
            {
                "preset": name,
                "error_total": nrmse(estimate[both], reference[both]),
                "error_interior": nrmse(estimate[inner], reference[inner]),
                "frame_ms": median_ms(frame, budget.repeats),
                "lighting_ms": lighting_ms,
                "lights": lighting.lights.count,
            }
        )
    return rows


def fixture_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "fixture",
        "The bundled fixture, end to end, per preset",
        "fixtures/demo replayed: its first bracket (8-bit) and first 512² subject frame through "
        "each preset; error against the all-texel render of the fake camera's true environment "
        "(area-averaged to 128×64) with the recorded analytic normals, at every 4th pixel each "
        "way (every 2nd in the full report); interior: 2 px off the silhouette.",
        plot=("frame_ms", "error_interior", "preset"),
    )
    if not (FIXTURE / "manifest.json").is_file():
        return table
    with ReplayCamera(str(FIXTURE)) as camera, ReplaySubject(str(FIXTURE)) as subject:
        bracket, frame = camera.capture_bracket(), subject.read()
        calibration = camera.factory_calibration()
        uri = camera.fixture.streams[camera.stream]["uri"]
    environment = open_camera(uri).truth.environment
    environment = cv2.resize(environment, (128, 64), interpolation=cv2.INTER_AREA)
    normals = read_image(FIXTURE / Fixture(str(FIXTURE)).streams["subject0"]["frames"][0]["truth_normals"])
    truth = Scene(environment, frame, normals, stride=4 if budget.quick else 2)
    interior = cv2.erode(frame.mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    table.rows += _preset_rows(truth, interior, bracket, calibration, timing, budget)
    return table


def real_probes_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "real_probes",
        "Lights on the real probes of ../shared/data/probes",
        "Each CC0 probe (area-averaged to the scene's map size) lights the fake subject; relit-"
        "image nRMSE of 128 lights per sampler against that probe's all-texel render, and the "
        "sampling time. Skipped in the quick report and where the data is absent.",
        plot=None,
    )
    probes = sorted(PROBES.glob("*.exr")) if PROBES.is_dir() and not budget.quick else []
    height = scene.env.solid_angle_sr.shape[0]
    for path in probes:
        radiance = cv2.resize(
            load_environment(f"file:{path}"), (2 * height, height), interpolation=cv2.INTER_AREA
        )
        probe = Scene.fake(radiance, scene.frame.intrinsics.width)
        for sampler in SAMPLERS:
            stage = LightsStage(sampler, 128)
            lights = stage(probe.env)
            table.rows.append(
                {
                    "probe": path.stem,
                    "sampler": sampler,
                    **_errors(probe, lights, PLASTIC),
                    "sample_ms": median_ms(lambda s=stage, e=probe.env: s(e), max(1, budget.repeats // 3)),
                }
            )
    return table


def memorial_sweep(scene: Scene, timing: _Timing, budget: Budget) -> Table:
    table = Table(
        "memorial",
        "Response recovery on the real Memorial sequence",
        "No truth here: the cross-exposure consistency, the RMS in stops of "
        "(g(Z_a) − g(Z_b)) − log(t_a/t_b) over well-exposed pixel pairs, per channel, for each "
        "method and OpenCV; ms of the fit. Skipped in the quick report and where "
        "../shared/data/memorial is absent.",
    )
    if budget.quick or not MEMORIAL.is_dir():
        return table
    bracket = FilesCamera(str(MEMORIAL)).capture_bracket()
    fits = {method: lambda m=method: recover_response(bracket, m).response for method in RESPONSE_METHODS}
    fits["cv2 debevec"] = lambda: opencv_response(bracket, "debevec")
    for name, fit in fits.items():
        start = time.perf_counter()
        response = fit()
        ms = (time.perf_counter() - start) * 1e3
        red, green, blue = cross_exposure_consistency(bracket, response)
        table.rows.append({"method": name, "stops_r": red, "stops_g": green, "stops_b": blue, "fit_ms": ms})
    return table


SWEEPS: dict[str, Callable[[Scene, _Timing, Budget], Table]] = {
    "lights": lights_sweep,
    "specular": specular_sweep,
    "sh9": sh9_sweep,
    "culling": culling_sweep,
    "normals": normals_sweep,
    "precision": precision_sweep,
    "merge": merge_sweep,
    "memorial": memorial_sweep,
    "real_probes": real_probes_sweep,
    "presets": presets_sweep,
    "fixture": fixture_sweep,
}


def timing_for(budget: Budget) -> _Timing:
    return _Timing(budget)
