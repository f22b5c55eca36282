"""Mains flicker divided out of the frames: the lamp's merged radiance stops pulsing and sits
at its true mean."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from station.core.colour import LUMINANCE
from station.core.frames import Bracket
from station.drivers.exposure_cycle import ExposureCycle
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.hdr.flicker import FlickerDetector
from station.hdr.flicker_compensation import MAX_AGE_S, compensate_flicker
from station.hdr.merge import MergeStage

EXPOSURES = (1 / 30, 1 / 480, 1 / 7680, 1 / 122880)


@pytest.fixture(scope="module")
def lit_brackets():
    camera = FakeMirrorBallCamera(
        width=160, height=160, supersample=1, env_height=64, pace=False, lamp=True, flicker_hz=100.0,
        flicker_depth=0.5,
    )  # fmt: skip
    calibration = camera.factory_calibration()
    detector = FlickerDetector(calibration.response)
    cycle = ExposureCycle(camera, EXPOSURES)
    brackets = []
    for k in range(90):  # 3 s at 30 fps
        detector.add(cycle.step())
        if k >= 60 and (bracket := cycle.bracket()) is not None:
            brackets.append(bracket)
    return camera, calibration, detector.report(), brackets


def _lamp_luminance(camera, calibration, brackets, report) -> np.ndarray:
    merge = MergeStage(calibration.response, calibration.noise)
    pixels, _ = camera.lamp_masks()
    return np.array(
        [
            (merge(compensate_flicker(b, calibration.response, report)).radiance[pixels] @ LUMINANCE).mean()
            for b in brackets
        ]
    )


def test_the_lamps_merged_radiance_stops_pulsing_and_keeps_its_true_mean(lit_brackets):
    camera, calibration, report, brackets = lit_brackets
    assert report.flickering and report.frequency_hz == 100.0
    raw = _lamp_luminance(camera, calibration, brackets, None)
    fixed = _lamp_luminance(camera, calibration, brackets, report)
    pixels, _ = camera.lamp_masks()
    truth = (camera.truth_radiance(0.0, 0.01)[pixels] @ LUMINANCE).mean()  # a whole period: the mean
    assert raw.std() / raw.mean() > 0.15  # short exposures catch the lamp at ±50%
    assert fixed.std() / fixed.mean() < 0.05
    assert fixed.mean() == pytest.approx(truth, rel=0.05)


def test_without_flicker_the_bracket_is_left_as_it_is(lit_brackets):
    _, calibration, _, brackets = lit_brackets
    assert compensate_flicker(brackets[0], calibration.response, None) is brackets[0]


def test_a_report_too_old_for_its_phase_is_not_used(lit_brackets):
    _, calibration, report, brackets = lit_brackets
    late = Bracket.of(
        [dataclasses.replace(f, timestamp_s=report.newest_s + MAX_AGE_S + 1.0) for f in brackets[-1].frames]
    )
    assert compensate_flicker(late, calibration.response, report) is late
