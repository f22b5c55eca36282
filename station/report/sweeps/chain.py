"""Whole-chain sweeps: the end-to-end presets on the fake, and on the bundled fixture."""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import cv2

from station.core import checkout
from station.core.calibration import Calibration
from station.core.frames import Bracket
from station.core.products import Lighting
from station.core.timing import median_ms
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fixture import Fixture
from station.drivers.replay import ReplayCamera, ReplaySubject
from station.drivers.sources import open_camera
from station.lighting.lights import LightsSettings
from station.loop.pipeline import Pipeline
from station.loop.settings import Settings
from station.probe.unwrap import EnvmapSettings
from station.report.accuracy import nrmse
from station.report.scene import Scene
from station.report.sweeps.common import PLASTIC, Budget, NotMeasuredError, Plot, RelightTiming, Rows, sweep
from station.subject.normals import NormalsSettings
from station.subject.relight import RelightSettings
from station.subject.tonemap import auto_exposure, tonemap_srgb8

__all__ = ["DEFAULT_PRESET", "PRESETS", "fixture_sweep", "presets_sweep"]

PRESETS = {
    "fast": Settings(
        envmap=EnvmapSettings(180, 90, supersample=1),
        lights=LightsSettings(count=32),
        relight=RelightSettings(diffuse="sh9", view="orthographic"),
    ),
    "balanced": Settings(),
    "reference": Settings(
        envmap=EnvmapSettings(720, 360, supersample=3),
        lights=LightsSettings(method="variance-min", count=256, cull_threshold=0.0),
        normals=NormalsSettings(method="eight"),
    ),
}
"""End-to-end presets; ``balanced`` is what ``station run`` uses (the settings' defaults)."""
DEFAULT_PRESET = "balanced"
PRESET_PLOT = Plot("frame_ms", "error_interior", label="preset", default=(("preset", DEFAULT_PRESET),))
"""The presets' Pareto plot: error against frame time, each point a preset, the default ringed."""


@sweep("presets", "Whole frame: end-to-end presets", plot=PRESET_PLOT)
def presets_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """The whole chain from a bracket of the fake camera (10-bit, noisy, sky with a sun 1e4×)
    through merge, unwrap, lights and specular map, and from the subject's depth through normals and
    relight; error: nRMSE of the relit frame against the all-texel render of the camera's true
    environment with the subject's analytic normals, over every pixel and over the interior (off
    silhouettes and creases, where any stencil straddles a jump in the true normal and which every
    preset shares). frame_ms: normals, relight and tone map of a 512² frame; lighting_ms: one
    bracket's lighting (its own thread)."""
    camera = FakeMirrorBallCamera(
        env_height=64 if budget.quick else 128, supersample=1 if budget.quick else 2
    )
    truth = Scene.fake(camera.truth.environment, 2 * scene.frame.intrinsics.width)
    yield from _preset_rows(truth, camera.capture_bracket(), camera.factory_calibration(), timing, budget)


def _preset_rows(
    truth: Scene,
    bracket: Bracket,
    calibration: Calibration,
    timing: RelightTiming,
    budget: Budget,
) -> Rows:
    """Each preset's whole-chain error on ``truth`` (from ``bracket`` and ``truth.frame``) and
    its times (the 512² frame of ``timing``)."""
    reference = truth.reference(PLASTIC)["total"]
    interior = truth.interior()
    for name, settings in PRESETS.items():
        pipeline = Pipeline(
            calibration, replace(settings, lights=replace(settings.lights, reuse_threshold=0.0))
        )
        lighting_ms = median_ms(partial(pipeline.light, bracket), max(1, budget.repeats // 4))
        lighting = pipeline.light(bracket)
        _, relit = pipeline.shade(truth.frame, lighting)
        estimate = relit.linear_rgb[truth.valid]
        both = relit.mask[truth.valid]
        inner = both & interior[truth.valid]
        exposure = auto_exposure(relit.linear_rgb, relit.mask)

        def frame(p: Pipeline = pipeline, e: float = exposure, light: Lighting = lighting) -> None:
            _, full = p.shade(timing.frame, light)
            tonemap_srgb8(full.linear_rgb, e)

        yield {
            "preset": name,
            "error_total": nrmse(estimate[both], reference[both]),
            "error_interior": nrmse(estimate[inner], reference[inner]),
            "frame_ms": median_ms(frame, budget.repeats),
            "lighting_ms": lighting_ms,
            "lights": lighting.lights.count,
        }


@sweep("fixture", "The bundled fixture, end to end, per preset", plot=PRESET_PLOT)
def fixture_sweep(scene: Scene, timing: RelightTiming, budget: Budget) -> Rows:
    """fixtures/demo replayed: its first bracket (8-bit) and first 512² subject frame through each
    preset; error against the all-texel render of the fake camera's true environment (area-averaged
    to 128×64) with the recorded analytic normals, at every 4th pixel each way (every 2nd in the
    full report); interior: 2 px off the silhouette."""
    fixture = checkout.DEMO_FIXTURE
    if not (fixture / "manifest.json").is_file():
        raise NotMeasuredError(
            f"The bundled fixture is missing ({fixture / 'manifest.json'} is absent); reinstall the package."
        )
    with ReplayCamera(str(fixture)) as camera, ReplaySubject(str(fixture)) as subject:
        bracket, frame = camera.capture_bracket(), subject.read()
        calibration = camera.factory_calibration()
        uri = camera.fixture.streams[camera.stream]["uri"]
    source = open_camera(uri)
    if calibration is None or not isinstance(source, FakeMirrorBallCamera):
        raise NotMeasuredError(
            f"The fixture at {fixture} was not recorded from the fake camera, "
            "so there is no truth to compare with."
        )

    environment = cv2.resize(source.truth.environment, (128, 64), interpolation=cv2.INTER_AREA)
    recording = Fixture(str(fixture))
    normals = recording.read(recording.streams["subject0"]["frames"][0]["truth_normals"])
    truth = Scene(environment, frame, normals, stride=4 if budget.quick else 2)
    yield from _preset_rows(truth, bracket, calibration, timing, budget)
