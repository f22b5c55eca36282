"""The sensor noise σ of a frame against its plate, on the pasted scene with known noise."""

from __future__ import annotations

import numpy as np

from station.subject.hull.background import noise_sigma_codes
from tests.subject.hull.plates import NOISE_CODES, noisy_codes, pasted_scene


def test_noise_sigma_is_measured_from_frame_against_plate():
    plate, frame, _ = pasted_scene()
    rng = np.random.default_rng(3)
    sigma = noise_sigma_codes(noisy_codes(frame, rng), noisy_codes(plate, rng))
    np.testing.assert_allclose(sigma, NOISE_CODES * np.sqrt(2), rtol=0.15)  # both noisy: √2 σ
