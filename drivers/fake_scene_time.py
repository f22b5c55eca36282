"""The time model of the fake camera's moving scene (:mod:`.fake_dynamics`): :class:`SceneTime`.

It answers, for any scene time t, whether the lamp is on and its exact mean weight over an
exposure (steps and flicker), the dimming, the sun's direction and the occluder's exact mean
coverage of each pixel column; the formulas are those of :mod:`.fake_dynamics`'s docstring. It is
pure arithmetic on time and the camera's options, apart from the rendering and the layers that
:class:`~.fake_dynamics.MovingScene` weights with it, so each module stays small and the time
model can be checked on its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from station.core.errors import StationError
from station.drivers.environments import SUN_DIRECTION

__all__ = ["MIN_STEP_PERIOD_S", "SceneTime"]

MIN_STEP_PERIOD_S = 1e-3
"""The shortest lamp toggling period: one exposure then spans at most a thousand toggles a second."""


@dataclass(frozen=True, kw_only=True)
class SceneTime:
    """The time model: when the lamp is on and how bright, where the sun and the occluder are.
    The fields are the camera's options of the same names (see :mod:`.fake_dynamics`)."""

    OPTIONS: ClassVar[tuple[str, ...]] = (
        "fps",
        "lamp",
        "step_at_s",
        "step_period_s",
        "sun_speed_deg_s",
        "dim_per_s",
        "occluder_speed_px_s",
        "occluder_width_px",
        "flicker_hz",
        "flicker_depth",
    )
    """The fields that are the camera's options (the image's width comes from its lens)."""

    fps: float
    lamp: bool
    step_at_s: float | None
    step_period_s: float | None
    sun_speed_deg_s: float
    dim_per_s: float
    occluder_speed_px_s: float
    occluder_width_px: float
    image_width_px: int
    flicker_hz: float
    flicker_depth: float

    def __post_init__(self) -> None:
        def finite(value: float) -> bool:
            return bool(np.isfinite(value))

        if not (finite(self.fps) and self.fps > 0):
            raise StationError(f"fps={self.fps} must be positive and finite")
        if self.step_at_s is not None and not (finite(self.step_at_s) and self.step_at_s >= 0):
            raise StationError(f"step_at_s={self.step_at_s} must be finite and not negative")
        if self.step_period_s is not None:
            if self.step_at_s is None:
                raise StationError(f"step_period_s={self.step_period_s} needs step_at_s, the first toggle")
            if not (finite(self.step_period_s) and self.step_period_s >= MIN_STEP_PERIOD_S):
                raise StationError(
                    f"step_period_s={self.step_period_s} must be finite and at least {MIN_STEP_PERIOD_S} s"
                )
        if not finite(self.sun_speed_deg_s):
            raise StationError(f"sun_speed_deg_s={self.sun_speed_deg_s} must be finite")
        if not (finite(self.dim_per_s) and 0 <= self.dim_per_s < 1):
            raise StationError(f"dim_per_s={self.dim_per_s} must lie in [0, 1)")
        if not finite(self.occluder_speed_px_s):
            raise StationError(f"occluder_speed_px_s={self.occluder_speed_px_s} must be finite")
        widest = self.image_width_px if self.occluder_speed_px_s else np.inf  # only a bar in the image
        if not (finite(self.occluder_width_px) and 0 < self.occluder_width_px <= widest):
            raise StationError(
                f"occluder_width_px={self.occluder_width_px} must lie in (0, {self.image_width_px}], "
                "the image's width"
            )
        if not (finite(self.flicker_hz) and self.flicker_hz >= 0):
            raise StationError(f"flicker_hz={self.flicker_hz} must be finite and not negative")
        if not (finite(self.flicker_depth) and 0 <= self.flicker_depth <= 1):
            raise StationError(f"flicker_depth={self.flicker_depth} must lie in [0, 1]")
        if self.flicker_hz > 0 and not self.has_lamp:
            raise StationError(
                f"flicker_hz={self.flicker_hz} flickers the lamp, so it needs lamp=1 or step_at_s"
            )

    @property
    def has_lamp(self) -> bool:
        """The lamp is on at some time."""
        return self.lamp or self.step_at_s is not None

    @property
    def flickers(self) -> bool:
        return self.flicker_hz > 0 and self.flicker_depth > 0

    @property
    def moving(self) -> bool:
        """Anything in the image changes with time."""
        return (
            self.step_at_s is not None
            or self.sun_speed_deg_s != 0
            or self.dim_per_s != 0
            or self.occluder_speed_px_s != 0
            or self.flickers
        )

    def frame_time(self, k: int) -> float:
        """Scene time at which frame k's exposure starts: k / fps."""
        return k / self.fps

    def _toggle(self, n: int) -> float:
        assert self.step_at_s is not None
        return self.step_at_s + n * (self.step_period_s or 0.0)

    def _toggles_up_to(self, t_s: float) -> int:
        """How many toggles T_n ≤ t_s."""
        if self.step_at_s is None or t_s < self.step_at_s:
            return 0
        if self.step_period_s is None:
            return 1
        count = int(np.floor((t_s - self.step_at_s) / self.step_period_s)) + 1
        while count > 0 and self._toggle(count - 1) > t_s:  # rounding in the division
            count -= 1
        while self._toggle(count) <= t_s:
            count += 1
        return count

    def step_times(self, until_s: float) -> list[float]:
        """The times T_n ≤ ``until_s`` at which the lamp toggles."""
        return [self._toggle(n) for n in range(self._toggles_up_to(until_s))]

    def lamp_on(self, t_s: float) -> bool:
        """Whether the lamp is on at t_s (on from a toggle's instant on)."""
        return self.lamp != (self._toggles_up_to(t_s) % 2 == 1)

    def lamp_mean(self, start_s: float, exposure_s: float) -> float:
        """The lamp's exact mean weight on(t) · (1 + depth · sin 2πft) over the exposure."""
        end_s = start_s + exposure_s
        inside = [self._toggle(n) for n in range(self._toggles_up_to(start_s), self._toggles_up_to(end_s))]
        edges = np.array([start_s, *inside, end_s])
        lit = (np.arange(len(edges) - 1) % 2 == 1) != self.lamp_on(start_s)
        u, v = edges[:-1][lit], edges[1:][lit]
        total = float((v - u).sum())
        if self.flickers:
            omega = 2.0 * np.pi * self.flicker_hz
            total += self.flicker_depth * float((np.cos(omega * u) - np.cos(omega * v)).sum()) / omega
        return total / exposure_s

    def dim(self, t_s: float) -> float:
        """The whole environment's scale at t_s: (1 − dim_per_s)^t."""
        return float((1.0 - self.dim_per_s) ** t_s)

    def sun_direction(self, t_s: float) -> np.ndarray:
        """The sun at t_s: :data:`~.environments.SUN_DIRECTION` turned about +Y by
        sun_speed_deg_s · t (right-handed, so its azimuth falls)."""
        angle = np.radians(self.sun_speed_deg_s * t_s)
        x, y, z = SUN_DIRECTION
        c, s = np.cos(angle), np.sin(angle)
        return np.array([c * x + s * z, y, c * z - s * x])

    def occluder_columns(self, start_s: float, exposure_s: float) -> np.ndarray:
        """Exact mean fraction (W,) of each pixel column that the bar covers over the exposure."""
        width, bar, speed = self.image_width_px, self.occluder_width_px, self.occluder_speed_px_s
        if speed == 0:
            return np.zeros(width)
        start = (-0.5 + speed * start_s) % width  # the bar's left edge as the exposure opens
        travel = speed * exposure_s
        lo, hi = min(start, start + travel), max(start, start + travel)
        copies = np.arange(np.floor((-0.5 - hi - bar) / width), np.ceil((width - 0.5 - lo) / width) + 1)
        # u: where each copy of the bar's left edge stands relative to pixel i's left edge i − 0.5
        shift = (copies * width)[:, None] - (np.arange(width) - 0.5)[None, :]
        if abs(travel) < 1e-6:  # the bar stands still within so short an exposure
            u = start + 0.5 * travel + shift
            cover = (np.clip(u + bar, 0, 1) - np.clip(u, 0, 1)).sum(axis=0)
        else:
            u0, u1 = start + shift, start + travel + shift
            cover = (
                _ramp_integral(u1 + bar) - _ramp_integral(u0 + bar) - _ramp_integral(u1) + _ramp_integral(u0)
            )
            cover = cover.sum(axis=0) / travel
        return np.clip(cover, 0.0, 1.0)


def _ramp_integral(u: np.ndarray) -> np.ndarray:
    """∫ clip(s, 0, 1) ds from −∞ to u: the overlap of [x, ∞) with a unit pixel, integrated."""
    return np.where(u <= 0, 0.0, np.where(u < 1, 0.5 * u * u, u - 0.5))
