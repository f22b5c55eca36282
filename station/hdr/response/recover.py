"""Recover a camera's inverse response per channel from an exposure bracket of a static scene.

:func:`recover_response` picks smooth, motion-free sample pixels that cover the code range
(:mod:`station.hdr.response.samples`), runs one of :data:`RESPONSE_METHODS` on each channel
with the black level it measured, and completes the curves
(:mod:`station.hdr.response.completion`): codes the data did not constrain are filled, the
curves made monotonic (reporting whether that was needed) and the channels put on one
scale, by a grey patch when given, else by the camera's own balance (equal exposure at the
mid codes, :func:`~station.core.calibration.reference_exposure`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from station.core.calibration import InverseResponse
from station.core.errors import StationError
from station.core.frames import Bracket
from station.core.registry import Method, Registry
from station.hdr.response.completion import balance_at_reference, balance_on_patch, complete
from station.hdr.response.curves import ChannelFit, ChannelSamples
from station.hdr.response.debevec1997 import DebevecOptions, debevec_1997
from station.hdr.response.mitsunaga1999 import MitsunagaOptions, mitsunaga_nayar_1999
from station.hdr.response.robertson2003 import RobertsonOptions, robertson_2003
from station.hdr.response.samples import DEFAULT_SAMPLES, black_level, select_samples

__all__ = ["DEFAULT_METHOD", "RESPONSE_METHODS", "ResponseFit", "recover_response"]

RESPONSE_METHODS: Registry[Callable[..., ChannelFit]] = Registry(
    "response method",
    Method(
        "debevec",
        debevec_1997,
        "P. Debevec and J. Malik (1997), Recovering High Dynamic Range Radiance Maps from Photographs",
        DebevecOptions,
    ),
    Method(
        "mitsunaga",
        mitsunaga_nayar_1999,
        "T. Mitsunaga and S. Nayar (1999), Radiometric Self Calibration",
        MitsunagaOptions,
    ),
    Method(
        "robertson",
        robertson_2003,
        "M. Robertson, S. Borman and R. Stevenson (2003), Estimation-theoretic approach to dynamic "
        "range enhancement using multiple exposures",
        RobertsonOptions,
    ),
)
"""Each fits one channel: (ChannelSamples, its options) → ChannelFit."""
DEFAULT_METHOD = "debevec"
"""Debevec–Malik: the method ``station calibrate`` uses unless told otherwise."""


@dataclass(frozen=True)
class ResponseFit:
    """The recovered response with what is needed to judge it."""

    method: str
    response: InverseResponse
    residual_stops: tuple[float, float, float]
    monotonic: tuple[bool, bool, bool]
    constrained_codes: tuple[tuple[int, int], ...]
    samples: int
    white: str
    details: tuple[dict, ...]

    def quality(self) -> dict:
        """The JSON-ready summary stored in calib.json."""
        return {
            "residual_stops": [round(r, 6) for r in self.residual_stops],
            "monotonic": list(self.monotonic),
            "constrained_codes": [list(c) for c in self.constrained_codes],
            "samples": self.samples,
            "white": self.white,
            "details": list(self.details),
        }


def recover_response(
    bracket: Bracket,
    method: str,
    *,
    samples: int | None = None,
    grey: tuple[int, int, int, int] | None = None,
    on_channel: Callable[[int], None] | None = None,
    **options: object,
) -> ResponseFit:
    """Fit the inverse response of ``bracket``'s camera with one of :data:`RESPONSE_METHODS`.

    ``options`` are the methods' own (``smoothness`` for debevec, ``max_degree`` and ``degree``
    for mitsunaga, ``iterations``, ``tolerance`` and ``smoothing`` for robertson); the chosen
    method takes its own and leaves the others'. ``on_channel(c)`` is called as each channel's
    fit (0, 1, 2: R, G, B), the work that takes the time, is done: a progress bar moves on it.
    """
    own = RESPONSE_METHODS.options(method, options)
    if len(bracket.frames) < 2:
        raise StationError(f"{method} needs a bracket of at least two exposures, not {len(bracket.frames)}")
    max_code = bracket.frames[0].max_code
    picked = select_samples(bracket, samples or DEFAULT_SAMPLES)
    log_t = np.log(np.array([f.exposure_s * f.gain for f in bracket.frames]))
    flat = np.stack([f.pixels.reshape(-1, 3)[picked] for f in bracket.frames], axis=1)  # (N, P, 3)
    blacks = black_level(bracket)
    fits = []
    for c in range(3):
        channel = ChannelSamples(flat[..., c].astype(np.int64), log_t, max_code, blacks[c])
        fits.append(RESPONSE_METHODS.call(method, channel, options=own))
        if on_channel is not None:
            on_channel(c)
    completed = [complete(fit.log_exposure, max_code, black) for fit, black in zip(fits, blacks, strict=True)]
    table = np.stack([table for table, _, _ in completed], axis=1)
    table = balance_at_reference(table)
    white = "camera (equal exposure at mid grey)"
    if grey is not None:
        table = balance_on_patch(bracket, table, grey)
        white = f"grey patch {list(grey)}"
    if not np.all(np.isfinite(table)):
        raise StationError(
            f"{method} produced a non-finite response; the bracket may not span enough exposure"
        )
    return ResponseFit(
        method=method,
        response=InverseResponse(bracket.bit_depth, table),
        residual_stops=(
            float(fits[0].residual_stops),
            float(fits[1].residual_stops),
            float(fits[2].residual_stops),
        ),
        monotonic=(completed[0][1], completed[1][1], completed[2][1]),
        constrained_codes=tuple(span for _, _, span in completed),
        samples=len(picked),
        white=white,
        details=tuple(f.detail for f in fits),
    )
