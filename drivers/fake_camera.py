"""A simulated mirror-ball camera that knows the truth: radiance, response and geometry.

It renders a perspective photo of a mirror ball (radius R, centre at distance d, possibly
off the principal point) reflecting an HDR environment, by exact ray–sphere reflection
with supersampling. Each frame then goes through a sensor model:

    x = sensitivity · balance · exposure_s · radiance      (1.0 = full well)
    electrons = x · full_well + N(0, x · full_well) + N(0, read_noise²)   (shot + read noise)
    code = round(response(clip(gain · electrons / full_well, 0, 1)) · (2**bits − 1))

``response`` is a filmic curve with a different gamma and shoulder per channel
(:class:`~.fake_sensor.FilmicResponse`; :mod:`.fake_sensor` also holds the truth), so a
pixel is saturated exactly when gain · x ≥ 1. ``balance`` is the camera's white balance, a
gain per channel that makes equal codes at mid grey mean equal radiance (the
convention ``station calibrate`` keeps, :func:`~station.core.calibration.reference_exposure`):
with the default curves blue gets 0.19 of green's
gain, so blue clips at ~5× the radiance green does and, as in real warm interiors, in few
pixels of a scene. Exposure changes reach the frames
``latency`` frames late. The rendering is done once at open; a frame costs only the
sensor model, which is what lets the fake drive the live loop.

``dropout_at_s`` simulates an unplugged camera: that many seconds after the first
grab, grabs raise :class:`~station.core.errors.CameraDisconnected` for ``dropout_s`` seconds,
and :meth:`reopen` succeeds only once they have passed.

The scene may move (:mod:`~.fake_dynamics`: a lamp that steps and flickers, a turning sun,
dimming, an occluder crossing the image; all off by default). Frame k then covers scene time
[k / fps, k / fps + exposure_s], its ``timestamp_s`` is the first grab's monotonic time + k / fps,
and its codes are the sensor model applied to :meth:`~FakeMirrorBallCamera.truth_radiance` over
that window. The camera's truth API over time (``truth_environment``, ``truth_layers``,
``truth_radiance``, ``occluder_coverage``, ``step_times``, ``lamp_on``, ``frame_time``) is its
:class:`~.fake_dynamics.MovingScene`'s, ``camera.scene``. A still scene behaves as it always
has: unpaced, stamped with the grab's monotonic time, the same codes for the same seed;
``pace`` given either way puts it on the scene's clock too. A paced camera cycles
exposures (:attr:`~station.drivers.camera.Camera.cycles_exposures`): its exposure pipeline
queues one setting per frame, as :meth:`set_exposure` models.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from station.core.calibration import Calibration, InverseResponse, NoiseModel
from station.core.errors import CameraDisconnected, StationError
from station.core.frames import Frame, Intrinsics
from station.core.mirrorball import BallGeometry
from station.drivers.camera import Camera
from station.drivers.fake_dynamics import MovingScene, build_scene
from station.drivers.fake_scene_time import SceneTime
from station.drivers.fake_sensor import FilmicResponse, MirrorBallTruth

__all__ = ["FakeMirrorBallCamera", "FilmicResponse", "MirrorBallTruth"]

MIN_EXPOSURE_S = 1e-6
MAX_EXPOSURE_S = 1.0
EXPOSURE_STEP_S = 1e-6
"""The fake's shutter: 1 µs to 1 s in 1 µs steps; other requests are clamped and rounded."""


def _check_camera(
    bits: int, supersample: int, reflectance: float, latency: int, ball: tuple[float, float]
) -> None:
    """One sentence for the first of the fake's settings that cannot be."""
    if bits not in (8, 10, 12, 14, 16):
        raise StationError(f"bits={bits} is not a sensor depth; use 8, 10, 12, 14 or 16")
    if supersample < 1:
        raise StationError(f"supersample={supersample} must be at least 1")
    if not 0 < reflectance <= 1:
        raise StationError(f"reflectance={reflectance} must lie in (0, 1]")
    if latency < 0:
        raise StationError(f"latency={latency} frames must not be negative")
    radius_m, distance_m = ball
    if not distance_m > radius_m > 0:
        raise StationError(f"the ball needs 0 < radius_m ({radius_m}) < distance_m ({distance_m})")


def _check_sizes(**sizes: int) -> None:
    for name, size in sizes.items():
        if size < 8:
            raise StationError(f"{name}={size} is too small; use at least 8")


def _check_positive(**amounts: float) -> None:
    for name, amount in amounts.items():
        if not (np.isfinite(amount) and amount > 0):
            raise StationError(f"{name}={amount} must be positive and finite")


def _check_not_negative(**amounts: float) -> None:
    if not all(np.isfinite(amount) and amount >= 0 for amount in amounts.values()):
        named = " and ".join(f"{name}={amount}" for name, amount in amounts.items())
        raise StationError(f"{named} must be finite and not negative")


def _lens_and_ball(
    width: int,
    height: int,
    focal_px: float | None,
    radius_m: float,
    distance_m: float,
    offset_px: tuple[float, float],
) -> tuple[Intrinsics, BallGeometry]:
    """The camera's pinhole lens and the ball in front of it, ``offset_px`` off the axis; without
    a focal length the ball fills 90% of the shorter side. The principal point is the image's
    centre in OpenCV's pixel convention (pixel centre i at x = i): ((width − 1) / 2, (height − 1) / 2)."""
    if focal_px is None:
        focal_px = 0.45 * min(width, height) / np.tan(np.arcsin(radius_m / distance_m))
    intrinsics = Intrinsics(focal_px, focal_px, (width - 1) / 2, (height - 1) / 2, width, height)
    towards = np.array([offset_px[0] / focal_px, -offset_px[1] / focal_px, -1.0])
    ball = BallGeometry(tuple(distance_m * towards / np.linalg.norm(towards)), radius_m)
    return intrinsics, ball


@dataclass(eq=False, repr=False, kw_only=True)
class FakeMirrorBallCamera(Camera):
    """The simulated Site A camera; see the module docstring for its model. Its options are
    the fields below, which ``fake://mirrorball?…`` takes as URI keys."""

    env: str = "sky"
    """The environment: ``sky``, ``panels``, ``rainbow``, ``band:FROM,TO`` (a rim decoy) or ``file:PATH``."""
    sun: float = 1e4
    """The sky's sun, times the zenith sky."""
    env_height: int = 256
    reflectance: float = 1.0
    supersample: int = 3
    """Rays per pixel side when the photo is rendered."""
    focal_px: float | None = None
    """None: the ball fills 90% of the shorter side."""
    width: int = 400
    height: int = 400
    radius_m: float = 0.05
    distance_m: float = 0.5
    """From the camera to the ball's centre."""
    offset_px: tuple[float, float] = (0.0, 0.0)
    """Where the ball sits off the principal point (x right, y down), in pixels."""
    bits: int = 10
    gain: float = 1.0
    sensitivity: float = 4.0
    """Sensor exposure fraction per radiance-second."""
    full_well: float = 20000.0
    read_noise: float = 4.0
    """Electrons."""
    response: FilmicResponse | None = None
    noise: bool = True
    """Shot and read noise on (off: exact codes)."""
    seed: int = 0
    latency: int = 1
    """Frames an exposure change takes to reach the image."""
    dropout_at_s: float | None = None
    """Seconds after the first grab at which the camera goes away (None: never)."""
    dropout_s: float = 2.0
    fps: float = 30.0
    """Frames per second of scene time: frame k's exposure starts at k / fps."""
    pace: bool | None = None
    """Deliver each frame when its exposure ends in real time, dropping frames a late consumer
    missed (None: exactly when the scene moves)."""
    lamp: bool = False
    """A warm lamp in the environment, on from t = 0 (:func:`~.environments.lamp`)."""
    lamp_radiance: float = 130.0
    """Its radiance (power ≈ the sky's whole: 4.0 in green against 4.5)."""
    step_at_s: float | None = None
    """When the lamp toggles (switches on if ``lamp`` is off, off if on); None: never."""
    step_period_s: float | None = None
    """After the first toggle, toggle again every this many seconds (None: once)."""
    sun_speed_deg_s: float = 0.0
    """The sky's sun turns about +Y at this rate (right-handed: its azimuth falls)."""
    dim_per_s: float = 0.0
    """The environment is scaled by (1 − dim_per_s)^t."""
    occluder_speed_px_s: float = 0.0
    """A dark bar crosses the image (in front of the ball) at this speed, wrapping (0: none)."""
    occluder_width_px: float = 40.0
    occluder_radiance: float = 0.02
    flicker_hz: float = 0.0
    """The lamp's light is modulated by 1 + flicker_depth · sin(2π flicker_hz t) (100 Hz on 50 Hz mains)."""
    flicker_depth: float = 0.3
    source_id: str = "fake-mirrorball"

    def __post_init__(self) -> None:
        _check_sizes(width=self.width, height=self.height, env_height=self.env_height)
        _check_camera(
            self.bits, self.supersample, self.reflectance, self.latency, (self.radius_m, self.distance_m)
        )
        _check_positive(gain=self.gain, sensitivity=self.sensitivity, full_well=self.full_well)
        _check_not_negative(read_noise=self.read_noise, sun=self.sun)
        if self.dropout_at_s is not None:
            _check_not_negative(dropout_at_s=self.dropout_at_s)
            _check_positive(dropout_s=self.dropout_s)
        intrinsics, ball = _lens_and_ball(
            self.width,
            self.height,
            self.focal_px,
            self.radius_m,
            self.distance_m,
            self.offset_px,
        )
        options = {name: getattr(self, name) for name in SceneTime.OPTIONS}
        self.scene: MovingScene
        self.scene, ball_mask = build_scene(
            SceneTime(**options, image_width_px=self.width),
            env=self.env,
            env_height=self.env_height,
            sun=self.sun,
            lamp_radiance=self.lamp_radiance,
            occluder_radiance=self.occluder_radiance,
            intrinsics=intrinsics,
            ball=ball,
            supersample=self.supersample,
            reflectance=self.reflectance,
        )
        response = self.response or FilmicResponse()
        self.truth = MirrorBallTruth(
            radiance=self.scene.radiance_at(0.0),
            ball_mask=ball_mask,
            environment=self.scene.truth_environment(0.0),
            response=response,
            ball=ball,
            intrinsics=intrinsics,
            sensitivity=self.sensitivity,
            full_well=self.full_well,
            read_noise=self.read_noise,
            balance=response.balance(self.bits),
        )
        self.live = True
        self.exposure_latency = self.latency
        self._pipeline_depth = self.latency  # the true latency, whatever a driver is told
        # The running state: noise generator, exposure in force and in flight, frame count.
        self._rng = np.random.default_rng(self.seed)
        self._current_s = 1.0 / 60.0
        self._in_flight: deque[float] = deque()
        self._next_frame = 0
        self._first_grab_s: float | None = None
        self._connected = True
        self._paced = self.scene.moving if self.pace is None else self.pace
        self._scene_clock = self.pace is not None or self.scene.moving
        self.cycles_exposures = self._paced

    # The truth over time (see the module docstring and :class:`~.fake_dynamics.MovingScene`).
    def truth_environment(self, t_s: float, height: int | None = None) -> np.ndarray:
        return self.scene.truth_environment(t_s, height)

    def truth_layers(self, t_s: float, height: int | None = None) -> list[tuple[float, np.ndarray]]:
        return self.scene.truth_layers(t_s, height)

    def truth_radiance(self, start_s: float, exposure_s: float) -> np.ndarray:
        return self.scene.truth_radiance(start_s, exposure_s)

    def occluder_coverage(self, start_s: float, exposure_s: float) -> np.ndarray:
        return self.scene.occluder_coverage(start_s, exposure_s)

    def step_times(self, until_s: float) -> list[float]:
        return self.scene.step_times(until_s)

    def lamp_masks(self, env_height: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self.scene.lamp_masks(env_height)

    def lamp_on(self, t_s: float) -> bool:
        return self.scene.lamp_on(t_s)

    def frame_time(self, k: int) -> float:
        return self.scene.frame_time(k)

    def factory_calibration(self) -> Calibration:
        """The true response and geometry: what a perfect ``station calibrate`` would find."""
        t = self.truth
        return Calibration(
            response=InverseResponse(self.bits, t.response.inverse_table(self.bits) / t.sensitivity),
            ball=t.ball,
            intrinsics=t.intrinsics,
            source=f"ground truth of {self.source_id}",
            noise=NoiseModel(t.full_well / self.gain, t.read_noise),
            method="truth",
            camera_id=self.source_id,
        )

    def nominal_intrinsics(self) -> Intrinsics:
        return self.truth.intrinsics

    def default_exposures(self) -> tuple[float, ...]:
        """Five exposures three stops apart, 1/30 s down to about 8 µs."""
        return tuple(self._applied(1.0 / 30.0 / 8.0**k) for k in reversed(range(5)))

    def set_exposure(self, seconds: float) -> float:
        applied = self._applied(seconds)
        depth = self._pipeline_depth
        self._in_flight = deque((list(self._in_flight) + [self._current_s] * depth)[:depth])
        self._current_s = applied
        return applied

    @staticmethod
    def _applied(seconds: float) -> float:
        if not (np.isfinite(seconds) and seconds > 0):
            raise StationError(f"exposure time {seconds!r} s must be positive and finite")
        steps = round(min(max(seconds, MIN_EXPOSURE_S), MAX_EXPOSURE_S) / EXPOSURE_STEP_S)
        return steps * EXPOSURE_STEP_S

    def reopen(self) -> None:
        if self._gone(time.monotonic()):
            raise CameraDisconnected(f"{self.source_id} is still disconnected")
        self._connected = True

    def _gone(self, now: float) -> bool:
        """Inside the configured dropout (``dropout_at_s`` after the first grab, for ``dropout_s``)."""
        if self.dropout_at_s is None or self._first_grab_s is None:
            return False
        return 0 <= now - self._first_grab_s - self.dropout_at_s < self.dropout_s

    def grab(self) -> Frame:
        now = time.monotonic()
        if self._first_grab_s is None:
            self._first_grab_s = now
        if self._gone(now):
            self._connected = False
        if not self._connected:
            raise CameraDisconnected(f"{self.source_id} stopped delivering frames (simulated dropout)")
        epoch_s, k = self._first_grab_s, self._next_frame
        if self._paced:  # the frames that started while the consumer was away are gone
            k = max(k, int((now - epoch_s) * self.fps))
        for _ in range(k - self._next_frame):  # a dropped frame still carries its exposure
            if self._in_flight:
                self._in_flight.popleft()
        exposure_s = self._in_flight.popleft() if self._in_flight else self._current_s
        start_s = self.frame_time(k)
        pixels = self.expose(exposure_s, start_s)
        if self._paced:
            time.sleep(max(0.0, epoch_s + start_s + exposure_s - time.monotonic()))
        self._next_frame = k + 1
        return Frame(
            pixels=pixels,
            bit_depth=self.bits,
            exposure_s=exposure_s,
            gain=self.gain,
            timestamp_s=epoch_s + start_s if self._scene_clock else time.monotonic(),
            sequence=k + 1,
            source_id=self.source_id,
        )

    def expose(self, exposure_s: float, start_s: float = 0.0) -> np.ndarray:
        """Integer codes for one exposure of the scene through the sensor model; a moving scene
        is seen over scene time [start_s, start_s + exposure_s]."""
        t = self.truth
        if self.scene.moving:
            x = t.exposure_fraction(exposure_s, self.truth_radiance(start_s, exposure_s))
        else:
            x = t.exposure_fraction(exposure_s)
        if self.noise:
            electrons = x * t.full_well
            shot = np.sqrt(np.maximum(electrons, 0.0))
            noise = shot * self._rng.standard_normal(x.shape, dtype=np.float32)
            noise += t.read_noise * self._rng.standard_normal(x.shape, dtype=np.float32)
            x = (electrons + noise) / t.full_well
        x = np.clip(self.gain * x, 0.0, 1.0)
        max_code = (1 << self.bits) - 1
        codes = np.rint(t.response.forward(x) * max_code)
        return codes.astype(np.uint8 if self.bits == 8 else np.uint16)
