"""The ``plate`` model's test (Horprasert et al. 1999) against its dense float64 statement."""

from __future__ import annotations

import numpy as np
import pytest

from station.subject.hull.background import noise_sigma_codes
from station.subject.hull.plate import plate_foreground
from tests.subject.hull.plates import LENS, noisy_codes, pasted_scene


def _horprasert(image, plate, sigma, threshold_sigmas, shadow_ratio):
    """The ``plate`` method's test, in float64 over every pixel, as the module docstring states it."""
    i, e = image / sigma, plate / sigma
    e_norm = np.linalg.norm(e, axis=-1)
    along = np.sum(i * e, axis=-1) / np.maximum(e_norm, 1e-6)
    across = np.linalg.norm(i - along[..., None] * e / np.maximum(e_norm, 1e-6)[..., None], axis=-1)
    k = threshold_sigmas
    return ~((across <= k) & (along >= shadow_ratio * e_norm - k) & (along <= e_norm + k))


@pytest.mark.parametrize("shadow_ratio", [0.7, 1.0])
def test_the_plate_test_runs_wherever_it_can_find_subject(shadow_ratio):
    """The prefilter passes over pixels within k σ of the plate only: the raw foreground is the
    dense test's, to float32's rounding at the threshold."""
    plate, frame, mask = pasted_scene()
    xs, ys = LENS.pixel_centres()
    shadow = (xs > 100) & (ys > 60) & ~mask
    frame = np.where(shadow[..., None], 0.75 * plate, frame)
    rng = np.random.default_rng(11)
    image, background = noisy_codes(frame, rng), noisy_codes(plate, rng)
    sigma = noise_sigma_codes(image, background)
    raw = plate_foreground(
        image, background, threshold_sigmas=4.0, shadow_ratio=shadow_ratio, noise_codes=None
    )
    dense = _horprasert(image.astype(float), background.astype(float), sigma, 4.0, shadow_ratio)
    assert np.count_nonzero(raw != dense) <= 1e-4 * raw.size
    assert np.count_nonzero(dense) >= 0.9 * np.count_nonzero(mask)  # the test has subject to find
