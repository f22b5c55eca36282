"""Every setting of a run, one dataclass per section of the config file.

The stages own their sections (:class:`~station.hdr.merge.MergeSettings`,
:class:`~station.probe.unwrap.EnvmapSettings`, :class:`~station.lighting.lights.LightsSettings`,
:class:`~station.subject.normals.NormalsSettings`, :class:`~station.subject.relight.RelightSettings`,
:class:`~station.core.material.Material`); the loop adds ``[run]`` and ``[kernels]``. Each
field's default is written once, on its dataclass, and each dataclass checks its own values,
so the config file, the command line and the report's presets cannot disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from station.core.errors import StationError
from station.core.frames import check_exposures
from station.core.lighting_message import MAX_MESSAGE_BYTES, PAYLOADS
from station.core.material import Material
from station.hdr.merge import MergeSettings
from station.lighting.lights import LightsSettings
from station.lighting.temporal import TemporalSettings
from station.probe.unwrap import EnvmapSettings
from station.subject.normals import NormalsSettings
from station.subject.relight import RelightSettings

__all__ = ["BRACKET_MODES", "KernelSettings", "RunSettings", "Settings", "SitesSettings"]

BRACKET_MODES = ("auto", "cycle", "bursts")


@dataclass(frozen=True)
class RunSettings:
    """``[run]``: what the loop connects, how long it runs and how often it lights."""

    camera: str | None = None
    """Probe camera URI (one machine: both sites in this process)."""
    lighting: str | None = None
    """Site B's lighting URI instead of a camera (Site A's tcp://HOST:5556, or a recorded
    replay://DIR?stream=lighting)."""
    subject: str | None = None
    """Subject depth + texture URI."""
    wall: tuple[str, ...] = ()
    """Wall output URIs."""
    frames: int | None = None
    """Stop after this many relit frames (unset: when the subject ends or on a stop)."""
    seconds: float | None = None
    """Stop after this many seconds past start-up (unset: no time limit)."""
    record_frames: int | None = None
    """Recording walls (files, video) get only the first N frames while the others go on (unset: all)."""
    calib: str | None = None
    """The camera's calib.json (unset: the camera's own, if it has one)."""
    exposures_s: tuple[float, ...] | None = None
    """Bracket times in seconds (unset: the camera's own bracket)."""
    bracket: str = "auto"
    """How brackets are captured: cycle (one exposure per frame, each frame completing a
    window of the newest frame per exposure), bursts (a whole bracket at a time, waiting out
    the exposure latency), or auto (cycle where the camera can)."""
    lighting_interval_s: float = 1.0
    """Seconds between lightings: with bursts the shortest (one costs the other core ~40 ms
    here), with the cycle the refresh while the probe does not change."""
    flicker_watch: bool = True
    """Whether the cycle watches the probe for mains flicker (:mod:`station.loop.flicker_watch`):
    it is divided out of the frames, the bracket check allows for it, and exposures of a flicker
    period or longer take whole periods."""
    change_threshold: float = 0.01
    """The share of change in the probe's raw frames since the last lighting beyond which the
    cycle lights at once (:mod:`station.hdr.frame_change`; 0: every frame)."""
    subject_queue: int = 1
    """Frames of a paced source that may wait for shading (the newest wins)."""
    stale_lighting_s: float | None = None
    """The lighting on the wall is stale when no good bracket came for this long (unset: the
    larger of 3 × lighting_interval_s and 3 s)."""
    first_lighting_timeout_s: float = 30.0
    """How long the run waits for its first usable bracket before it gives up."""
    reconnect_first_s: float = 0.1
    """The first wait before a lost camera is reopened; each failed try doubles it, up to reconnect_max_s."""
    reconnect_max_s: float = 2.0
    """The longest wait between tries to reopen a lost camera."""

    def __post_init__(self) -> None:
        if self.camera and self.lighting:
            raise StationError(
                "--camera and --lighting exclude each other: the lighting comes from this station's "
                "camera or from Site A, not both"
            )
        if self.frames is not None and self.frames < 1:
            raise StationError(f"--frames {self.frames} must be at least 1")
        if self.record_frames is not None and self.record_frames < 1:
            raise StationError(f"record_frames = {self.record_frames} must be at least 1")
        if self.exposures_s is not None:
            object.__setattr__(self, "exposures_s", check_exposures(self.exposures_s))
        if self.bracket not in BRACKET_MODES:
            raise StationError(f"bracket = {self.bracket!r} must be one of {', '.join(BRACKET_MODES)}")
        if not (math.isfinite(self.change_threshold) and self.change_threshold >= 0):
            raise StationError(f"change_threshold = {self.change_threshold} must be finite and not negative")
        interval = self.lighting_interval_s
        if not (math.isfinite(interval) and interval >= 0):
            raise StationError(
                f"lighting_interval_s = {interval} must be a finite number of seconds, 0 or more"
            )
        for name in (
            "seconds",
            "stale_lighting_s",
            "first_lighting_timeout_s",
            "reconnect_first_s",
            "reconnect_max_s",
        ):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise StationError(f"{name} = {value} must be a finite, positive number of seconds")
        if self.subject_queue < 1:
            raise StationError(f"subject_queue = {self.subject_queue} must be at least 1")

    @property
    def stale_after_s(self) -> float:
        """Seconds without a good bracket after which the lighting on the wall is stale."""
        if self.stale_lighting_s is not None:
            return self.stale_lighting_s
        return max(3.0 * self.lighting_interval_s, 3.0)


@dataclass(frozen=True)
class KernelSettings:
    """``[kernels]``: the OpenCL device."""

    device: str | None = None
    """A piece of the platform or device name, ``:N`` for the N-th match (as ``STATION_CL_DEVICE``,
    which wins when both are set); unset: a GPU first, then the fastest CPU platform."""


@dataclass(frozen=True)
class SitesSettings:
    """``[sites]``: Site A publishing its lighting and Site B subscribing (:mod:`station.loop.sites`)."""

    site: str = ""
    """This site's name in the messages it publishes (unset: the host name)."""
    bind: str = "tcp://127.0.0.1:5556"
    """Where Site A publishes (``station publish --bind``); another address than loopback needs keys."""
    keys: str | None = None
    """This site's key folder from ``station keys`` (unset: loopback only, unencrypted)."""
    payload: str = "maps"
    """What Site A sends (maps: the environment, irradiance and specular maps, 0.57 MB at 360×180;
    env: the environment only, 0.46 MB, and Site B prefilters it)."""
    maps_dtype: str = "float16"
    """How lat-long maps travel: float16 (half the bytes; 2⁻¹¹ relative rounding) or float32."""
    heartbeat_s: float = 1.0
    """ZMTP heartbeat interval: each end pings the other this often."""
    heartbeat_timeout_s: float = 3.0
    """A peer silent for this long is taken as gone: its connection is closed and redialled."""
    max_message_bytes: int = MAX_MESSAGE_BYTES
    """Site B drops a larger lighting message (and libzmq a larger frame, MAXMSGSIZE)."""

    def __post_init__(self) -> None:
        if self.payload not in PAYLOADS:
            raise StationError(f"[sites] payload = {self.payload!r} must be one of {', '.join(PAYLOADS)}")
        if self.maps_dtype not in ("float16", "float32"):
            raise StationError(f"[sites] maps_dtype = {self.maps_dtype!r} must be float16 or float32")
        for name in ("heartbeat_s", "heartbeat_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.01 <= value <= 3600):
                raise StationError(f"[sites] {name} = {value} must be between 0.01 and 3600 seconds")
        if self.heartbeat_timeout_s <= self.heartbeat_s:
            raise StationError("[sites] heartbeat_timeout_s must be longer than heartbeat_s")
        if not 4096 <= self.max_message_bytes <= 2**31 - 1:
            raise StationError(
                f"[sites] max_message_bytes = {self.max_message_bytes} must be 4096 to 2³¹ − 1"
            )


@dataclass(frozen=True)
class Settings:
    """All sections; a section the config file leaves out keeps its defaults."""

    run: RunSettings = field(default_factory=RunSettings)
    merge: MergeSettings = field(default_factory=MergeSettings)
    envmap: EnvmapSettings = field(default_factory=EnvmapSettings)
    lights: LightsSettings = field(default_factory=LightsSettings)
    temporal: TemporalSettings = field(default_factory=TemporalSettings)
    normals: NormalsSettings = field(default_factory=NormalsSettings)
    relight: RelightSettings = field(default_factory=RelightSettings)
    material: Material = field(default_factory=Material)
    kernels: KernelSettings = field(default_factory=KernelSettings)
    sites: SitesSettings = field(default_factory=SitesSettings)
