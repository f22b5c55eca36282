"""Coherent point lights (:mod:`station.lighting.coherent`) against the exact float64 references.

Every figure is measured against the all-pixel integrals of :mod:`station.report.accuracy` at
300 fixed normals: irradiance E(n) and the Phong lobe of exponent 20. The maps are the ``sky``
(sun 1e4×) at 360×180 with 3% multiplicative noise per texel and channel (a still scene seen
by a noisy camera), and the same with the sun turning 1° a map about +Y (0.8° of arc at its
37° elevation). ``python -m tests.lighting.test_coherent`` prints the figures (a)–(d),
the cost per update and the fake camera's chain among them.

Flicker is the RMS change of a quantity from map to map over its RMS. The true irradiance
flickers too (the noise on the sun's few texels is real light), so the lights are also judged
by the flicker of their error (estimate − truth), which is the sampler's own.
"""

from __future__ import annotations

import functools
import statistics
import time
from dataclasses import dataclass, replace

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import StationError
from station.core.lightset import LightSet, irradiance
from station.core.products import EnvironmentMap
from station.drivers.environments import SUN_DIRECTION, load_environment, sky, sun_disk
from station.lighting.coherent import CoherentCut, CutUpdate
from station.lighting.lights import LightsSettings, LightsStage
from station.lighting.sampling import CUTS, SAMPLERS, partition
from station.lighting.sampling_tables import Tables, Workspace
from station.report.accuracy import exact_irradiance, exact_lobe, nrmse, unit_vectors

HEIGHT = 180
WIDTH = 2 * HEIGHT
SOLID = latlong_solid_angles(WIDTH, HEIGHT)
COUNT = 128
SHININESS = 20
NORMALS = unit_vectors(300, seed=11)
NOISE = 0.03
STILL_FRAMES = 10
MOVING_FRAMES = 20
STEP_DEG = 1.0
IRRADIANCE_MARGIN = 1.1
"""Coherent lights' irradiance nRMSE is within 10% of fresh lights' (median over the maps)."""
LOBE_MARGIN = 1.15
"""And their Phong lobe's (n = 20) within 15%."""
NEW_LIGHT_MARGIN = 1.25
"""A second sun switched on is mended, not cut afresh: its irradiance nRMSE within 25% of fresh's
(variance minimisation measured +14%: by its own measure the kept regions are as good)."""


def _noisy(env: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (env * (1.0 + NOISE * rng.standard_normal(env.shape))).astype(np.float32)


def _turned(degrees: float) -> np.ndarray:
    """:data:`SUN_DIRECTION` turned by ``degrees`` about +Y."""
    a = np.radians(degrees)
    turn = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    return turn @ SUN_DIRECTION


@functools.cache
def _maps(sequence: str) -> tuple[np.ndarray, ...]:
    if sequence == "still":
        env = load_environment("sky", HEIGHT)
        return tuple(_noisy(env, seed) for seed in range(STILL_FRAMES))
    if sequence == "moving":
        return tuple(
            _noisy(sky(HEIGHT, 1e4, sun_direction=_turned(STEP_DEG * k)), 100 + k)
            for k in range(MOVING_FRAMES)
        )
    raise ValueError(sequence)


def _lobe(directions: np.ndarray, power: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Σ P max(0, r·d)^n of point lights at unit axes r (M, 3)."""
    return np.maximum(axes @ directions.T, 0.0) ** SHININESS @ power


@dataclass(frozen=True)
class Run:
    """Per map: the truth and both samplers' irradiance and lobe at :data:`NORMALS`."""

    truth_e: np.ndarray
    truth_lobe: np.ndarray
    fresh_e: np.ndarray
    fresh_lobe: np.ndarray
    coherent_e: np.ndarray
    coherent_lobe: np.ndarray
    updates: tuple[CutUpdate, ...]
    brightest: np.ndarray
    """Direction of the coherent set's most powerful light, per map."""
    fresh_brightest: np.ndarray


@functools.cache
def _run(method: str, sequence: str) -> Run:
    cut = CoherentCut(method, COUNT)
    workspace = Workspace(WIDTH, HEIGHT)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("te", "tl", "fe", "fl", "ce", "cl", "b", "fb")}
    updates = []
    for env in _maps(sequence):
        fresh = SAMPLERS.call(method, env, SOLID, COUNT, workspace=workspace)
        coherent = cut(env, SOLID, workspace)
        assert cut.last is not None
        updates.append(cut.last)
        rows["te"].append(exact_irradiance(env, NORMALS))
        rows["tl"].append(exact_lobe(env, NORMALS, SHININESS))
        for tag, (directions, power, solid) in (("f", fresh), ("c", coherent)):
            rows[tag + "e"].append(irradiance(LightSet(directions, power, solid), NORMALS))
            rows[tag + "l"].append(_lobe(directions, power, NORMALS))
        rows["b"].append(coherent[0][np.argmax(coherent[1].sum(axis=1))])
        rows["fb"].append(fresh[0][np.argmax(fresh[1].sum(axis=1))])
    a = {k: np.array(v) for k, v in rows.items()}
    return Run(a["te"], a["tl"], a["fe"], a["fl"], a["ce"], a["cl"], tuple(updates), a["b"], a["fb"])


def _errors(estimates: np.ndarray, truths: np.ndarray) -> np.ndarray:
    return np.array([nrmse(e, t) for e, t in zip(estimates, truths, strict=True)])


def _flicker(values: np.ndarray, scale: np.ndarray) -> float:
    """RMS change from map to map of ``values`` (maps, …) over the RMS of ``scale``."""
    return float(np.sqrt(np.mean(np.diff(values, axis=0) ** 2)) / np.sqrt(np.mean(scale**2)))


def _off_sun_deg(directions: np.ndarray) -> np.ndarray:
    """Angles (degrees) of one direction per map of the moving sequence from its sun."""
    suns = np.array([_turned(STEP_DEG * k) for k in range(len(directions))])
    return np.degrees(np.arccos(np.clip(np.sum(directions * suns, axis=1), -1.0, 1.0)))


def _tiles_the_map(boxes: np.ndarray) -> bool:
    cover = np.zeros((HEIGHT, WIDTH), int)
    for r0, r1, c0, c1 in boxes:
        cover[r0:r1, c0:c1] += 1
    return bool(np.all(cover == 1)) and bool(
        np.all((boxes[:, 1] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 2]))
    )


# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", list(CUTS))
@pytest.mark.parametrize("count", [1, 7, 128, 255])
def test_the_exposed_partition_is_the_samplers_own_cut_bit_for_bit(method, count):
    env = _maps("still")[0]
    boxes = partition(method, env, SOLID, count)
    assert boxes.shape == (count, 4) and _tiles_the_map(boxes)
    fresh = SAMPLERS.call(method, env, SOLID, count)
    table = Tables(env, SOLID, moments=CUTS[method].moments)
    for got, want in zip(table.regions(boxes), fresh, strict=True):
        np.testing.assert_array_equal(got, want)
    first = CoherentCut(method, count)(env, SOLID)  # the first map is cut afresh
    for got, want in zip(first, fresh, strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("method", list(CUTS))
def test_every_update_keeps_n_regions_that_partition_the_map_and_conserve_energy(method):
    cut = CoherentCut(method, COUNT)
    sunny = _maps("moving")[:6]
    spike = load_environment("sky", HEIGHT, sun=0.0)
    spike[40, 250] = 1e6 * np.median(spike)  # one texel a million times the sky, then moved
    moved = spike.copy()
    moved[40, 250], moved[41, 252] = moved[40, 251], spike[40, 250]
    for env in (*sunny, spike, moved, load_environment("panels", HEIGHT)):
        directions, power, solid = cut(env, SOLID)
        assert len(directions) == COUNT and _tiles_the_map(cut.boxes)
        total = (env.astype(np.float64) * SOLID[..., None]).sum(axis=(0, 1))
        np.testing.assert_allclose(power.sum(axis=0), total, rtol=1e-6)  # float32 texels, float64 sums
        assert solid.sum() == pytest.approx(4 * np.pi, rel=1e-12)
        np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-12)
        # The same tables as a fresh cut: the partitions' sums agree to float64 rounding.
        fresh = SAMPLERS.call(method, env, SOLID, COUNT)[1].sum(axis=0)
        np.testing.assert_allclose(power.sum(axis=0), fresh, rtol=1e-12)


@pytest.mark.parametrize("method", list(CUTS))
def test_a_coherent_irradiance_on_the_noisy_sky_is_within_the_margin_of_fresh(method):
    """(a): the kept partition is as accurate as a fresh one against the exact integral."""
    run = _run(method, "still")
    assert all(not u.fresh and u.resplit == 0 for u in run.updates[1:])  # noise re-splits nothing
    fresh, coherent = _errors(run.fresh_e, run.truth_e), _errors(run.coherent_e, run.truth_e)
    assert np.median(coherent) <= IRRADIANCE_MARGIN * np.median(fresh)
    assert np.median(coherent) <= {"median-cut": 0.004, "variance-min": 0.003}[method]  # DESIGN.md's
    lobe = _errors(run.coherent_lobe, run.truth_lobe)
    assert np.median(lobe) <= LOBE_MARGIN * np.median(_errors(run.fresh_lobe, run.truth_lobe))


@pytest.mark.parametrize("method", list(CUTS))
def test_b_coherent_lights_flicker_no_more_than_the_light_itself(method):
    """(b): fresh cuts add their own flicker (median cut 0.14% of E, 2.0% of the lobe); kept
    ones add at most a tenth of a percent, under half of fresh's, and follow the true flicker."""
    run = _run(method, "still")
    for truth, fresh, coherent in (
        (run.truth_e, run.fresh_e, run.coherent_e),
        (run.truth_lobe, run.fresh_lobe, run.coherent_lobe),
    ):
        own = _flicker(coherent - truth, truth)
        assert own <= 0.001 and own <= 0.5 * _flicker(fresh - truth, truth)
        assert _flicker(coherent, coherent) == pytest.approx(_flicker(truth, truth), rel=0.05)


@pytest.mark.parametrize("method", list(CUTS))
def test_c_the_lights_follow_a_slowly_moving_sun(method):
    """(c): over 20 maps the sun turns 19°; the kept lights' error stays within the margin of a
    fresh cut's on every map, their brightest light stays on the sun, and the partition is
    mended (median cut: about one re-split a map), never cut afresh."""
    run = _run(method, "moving")
    fresh, coherent = _errors(run.fresh_e, run.truth_e), _errors(run.coherent_e, run.truth_e)
    assert np.median(coherent) <= IRRADIANCE_MARGIN * np.median(fresh)
    assert coherent.max() <= IRRADIANCE_MARGIN * fresh.max()
    lobe = _errors(run.coherent_lobe, run.truth_lobe)
    assert np.median(lobe) <= LOBE_MARGIN * np.median(_errors(run.fresh_lobe, run.truth_lobe))
    coherent_off, fresh_off = _off_sun_deg(run.brightest), _off_sun_deg(run.fresh_brightest)
    assert coherent_off.max() <= max(fresh_off.max(), 0.25) + 0.25
    assert not any(u.fresh for u in run.updates[1:])
    resplits = [u.resplit for u in run.updates[1:]]
    assert max(resplits) <= 3
    if method == "median-cut":
        assert sum(resplits) >= len(resplits) // 2


def test_a_lamp_switched_on_is_re_split_in_place_and_another_scene_is_cut_afresh():
    before = load_environment("sky", HEIGHT)
    lamp = np.array([-0.6, 0.2, 0.5]) / np.linalg.norm([-0.6, 0.2, 0.5])
    after = (before + sun_disk(HEIGHT, 1e4, lamp)).astype(np.float32)
    truth = exact_irradiance(after, NORMALS)
    for method in CUTS:
        cut = CoherentCut(method, COUNT)
        cut(before, SOLID)
        lights = LightSet(*cut(after, SOLID))
        assert cut.last is not None and not cut.last.fresh
        fresh = LightSet(*SAMPLERS.call(method, after, SOLID, COUNT))
        assert nrmse(irradiance(lights, NORMALS), truth) <= NEW_LIGHT_MARGIN * nrmse(
            irradiance(fresh, NORMALS), truth
        )
        assert np.max(lights.directions @ lamp) > np.cos(np.radians(0.5))  # a light on the lamp
        panels = load_environment("panels", HEIGHT)
        again = cut(panels, SOLID)
        assert cut.last.fresh
        for got, want in zip(again, SAMPLERS.call(method, panels, SOLID, COUNT), strict=True):
            np.testing.assert_array_equal(got, want)
    cut = CoherentCut("median-cut", COUNT)
    cut(before, SOLID)
    cut(after, SOLID)
    assert cut.last is not None and cut.last.resplit >= 1


def _env(radiance: np.ndarray) -> EnvironmentMap:
    height, width = radiance.shape[:2]
    return EnvironmentMap(radiance, np.ones((height, width), bool), latlong_solid_angles(width, height), 0)


def test_the_lights_stage_keeps_the_partition_per_size_method_and_count():
    maps = _maps("still")[:3]
    stage = LightsStage(LightsSettings("median-cut", COUNT, cull_threshold=0.0))
    first = stage(_env(maps[0]))
    assert stage.last_update == CutUpdate(fresh=True, bad=0, resplit=0)
    second = stage(_env(maps[1]))
    assert stage.last_update is not None and not stage.last_update.fresh
    fresh = SAMPLERS.call("median-cut", maps[1], SOLID, COUNT)
    assert not np.array_equal(second.directions, fresh[0])  # the kept regions, not a new cut
    np.testing.assert_allclose(second.power_rgb.sum(axis=0), fresh[1].sum(axis=0), rtol=1e-12)
    assert np.degrees(np.arccos(np.clip(np.sum(first.directions * second.directions, 1), -1, 1))).max() < 1
    stage(_env(load_environment("sky", 90)))  # another size: afresh
    assert stage.last_update is not None and stage.last_update.fresh
    stage.settings = replace(stage.settings, count=64)  # another count: afresh
    assert stage(_env(maps[2])).count == 64 and stage.last_update.fresh
    stage.settings = replace(stage.settings, method="variance-min")
    stage(_env(maps[2]))
    assert (
        stage.coherence is not None and stage.coherence.method == "variance-min" and stage.last_update.fresh
    )
    off = LightsStage(LightsSettings("median-cut", COUNT, cull_threshold=0.0, coherent=False))
    off(_env(maps[0]))
    np.testing.assert_array_equal(off(_env(maps[1])).directions, fresh[0])
    assert off.last_update is None
    for grid in ("latlong", "rings"):  # fixed grids already: nothing is kept
        stage = LightsStage(LightsSettings(grid, COUNT, cull_threshold=0.0))
        stage(_env(maps[0]))
        np.testing.assert_array_equal(
            stage(_env(maps[1])).power_rgb, SAMPLERS.call(grid, maps[1], SOLID, COUNT)[1]
        )
        assert stage.coherence is None


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"resplit_factor": 1.0}, "resplit factor 1.0 must be a finite number above 1"),
        ({"resplit_factor": float("nan")}, "resplit factor nan must be a finite number above 1"),
        ({"recut_share": 0.0}, r"recut share 0.0 must lie in \(0, 1\]"),
        ({"recut_share": 1.5}, r"recut share 1.5 must lie in \(0, 1\]"),
        ({"coherent": "yes"}, "coherent 'yes' must be true or false"),
    ],
)
def test_bad_coherence_settings_say_which_value_is_wrong(settings, message):
    with pytest.raises(StationError, match=message):
        LightsSettings(**settings)


# ---------------------------------------------------------------------------------------------
# The figures: python -m tests.lighting.test_coherent


def _camera_flicker(method: str, frames: int = 8) -> tuple[float, float, float, float]:
    """Own flicker of fresh and coherent lights (E, lobe) on the fake camera's merged and
    unwrapped brackets of one still scene, against each map's exact integrals."""
    from station.drivers.fake_camera import FakeMirrorBallCamera
    from station.hdr.merge import MergeSettings
    from station.loop.pipeline import Pipeline
    from station.loop.settings import Settings
    from station.probe.unwrap import EnvmapSettings

    camera = FakeMirrorBallCamera(width=200, height=200, env_height=HEIGHT, supersample=2, latency=0)
    settings = Settings(
        merge=MergeSettings(backend="numpy"),
        envmap=EnvmapSettings(WIDTH, HEIGHT),
        lights=LightsSettings(method, COUNT, cull_threshold=0.0, reuse_threshold=0.0),
    )
    pipeline = Pipeline(camera.factory_calibration(), settings)
    exposures = (1 / 120000, 1 / 7500, 1 / 480, 1 / 30)
    truth_e, truth_l, fresh_e, fresh_l, coh_e, coh_l = ([] for _ in range(6))
    for _ in range(frames):
        lighting = pipeline.light(camera.capture_bracket(exposures))
        env = lighting.env.radiance
        fresh = LightSet(*SAMPLERS.call(method, env, SOLID, COUNT))
        truth_e.append(exact_irradiance(env, NORMALS))
        truth_l.append(exact_lobe(env, NORMALS, SHININESS))
        fresh_e.append(irradiance(fresh, NORMALS))
        fresh_l.append(_lobe(fresh.directions, fresh.power_rgb, NORMALS))
        coh_e.append(irradiance(lighting.lights, NORMALS))
        coh_l.append(_lobe(lighting.lights.directions, lighting.lights.power_rgb, NORMALS))
    te, tl = np.array(truth_e), np.array(truth_l)
    return (
        _flicker(np.array(fresh_e) - te, te),
        _flicker(np.array(coh_e) - te, te),
        _flicker(np.array(fresh_l) - tl, tl),
        _flicker(np.array(coh_l) - tl, tl),
    )


def _cost_ms(method: str, repeats: int = 40) -> tuple[float, float]:
    maps = _maps("still")
    workspace = Workspace(WIDTH, HEIGHT)
    cut = CoherentCut(method, COUNT)
    cut(maps[0], SOLID, workspace)
    fresh, coherent = [], []
    for k in range(repeats):
        env = maps[k % len(maps)]
        start = time.perf_counter()
        SAMPLERS.call(method, env, SOLID, COUNT, workspace=workspace)
        fresh.append(time.perf_counter() - start)
        start = time.perf_counter()
        cut(env, SOLID, workspace)
        coherent.append(time.perf_counter() - start)
    return 1e3 * statistics.median(fresh), 1e3 * statistics.median(coherent)


def main() -> None:
    pct = 100.0
    print(f"{COUNT} lights, {WIDTH}×{HEIGHT} sky (sun 1e4), {len(NORMALS)} normals, lobe n = {SHININESS}")
    for method in CUTS:
        still, moving = _run(method, "still"), _run(method, "moving")
        print(f"\n{method}")
        for name, run in (("(a) still, 3% noise", still), ("(c) sun 1°/map", moving)):
            e = [np.median(_errors(x, run.truth_e)) * pct for x in (run.fresh_e, run.coherent_e)]
            lo = [np.median(_errors(x, run.truth_lobe)) * pct for x in (run.fresh_lobe, run.coherent_lobe)]
            print(
                f"  {name}: E nRMSE fresh {e[0]:.3f}% coherent {e[1]:.3f}%;"
                f" lobe fresh {lo[0]:.2f}% coherent {lo[1]:.2f}%"
            )
        print(
            "  (b) flicker E: truth {:.3f}% fresh {:.3f}% coherent {:.3f}%; own (error) fresh {:.4f}% "
            "coherent {:.4f}%".format(
                *(pct * _flicker(x, x) for x in (still.truth_e, still.fresh_e, still.coherent_e)),
                pct * _flicker(still.fresh_e - still.truth_e, still.truth_e),
                pct * _flicker(still.coherent_e - still.truth_e, still.truth_e),
            )
        )
        print(
            "      flicker lobe: truth {:.3f}% fresh {:.3f}% coherent {:.3f}%; own fresh {:.4f}% "
            "coherent {:.4f}%".format(
                *(pct * _flicker(x, x) for x in (still.truth_lobe, still.fresh_lobe, still.coherent_lobe)),
                pct * _flicker(still.fresh_lobe - still.truth_lobe, still.truth_lobe),
                pct * _flicker(still.coherent_lobe - still.truth_lobe, still.truth_lobe),
            )
        )
        camera = [pct * v for v in _camera_flicker(method)]
        print(
            f"      fake camera brackets, own flicker E fresh {camera[0]:.4f}% coherent {camera[1]:.4f}%;"
            f" lobe fresh {camera[2]:.4f}% coherent {camera[3]:.4f}%"
        )
        resplits = [u.resplit for u in moving.updates[1:]]
        off, fresh_off = _off_sun_deg(moving.brightest).max(), _off_sun_deg(moving.fresh_brightest).max()
        print(
            f"  (c) re-splits per update {resplits} (mean {np.mean(resplits):.2f}), "
            f"recuts {sum(u.fresh for u in moving.updates[1:])}; brightest light ≤ {off:.2f}° off the sun"
            f" (fresh {fresh_off:.2f}°)"
        )
        fresh_ms, coherent_ms = _cost_ms(method)
        print(f"  (d) median cost per update: fresh {fresh_ms:.2f} ms, coherent {coherent_ms:.2f} ms")


if __name__ == "__main__":
    main()
