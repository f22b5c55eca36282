"""Site B's lighting thread: receive Site A's messages, check them, complete them for this
site's material, and publish the newest good lighting to the shading thread and the walls.

It stands where :class:`~station.loop.lighting_worker.LightingWorker` stands on one machine,
with the same face to :class:`~station.loop.live.LiveLoop`. Nothing from the network reaches
a wall unchecked: each message is decoded by :func:`~station.core.lighting_decode.decode`
(format, version, shapes, size, values) and its sequence is checked (an older one of the same
session is refused; the same one again, a late joiner's snapshot sent to all, is a duplicate).
Each refusal is one warning (per reason, until a good message comes) and a count in the
telemetry's ``site_a.rejected``, and the last good lighting stays.

What the message leaves out, or made for another material, Site B makes from the received
environment (:class:`LightingCompletion`): the irradiance map, SH9 and the prefiltered
specular map for its own Phong exponent, timed as the ``complete`` stage.

The lighting is stale when Site A's connection is down (the heartbeats stopped) or when no
lighting or confirm came for ``stale_after_s``: telemetry, the status line and the web wall say
so, and the wall goes on relighting with the last good lighting until Site A is back.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from typing import Any, Protocol

from station.core.errors import EndOfStream, StationError
from station.core.lighting_decode import decode, header_kind
from station.core.lighting_message import REJECT_REASONS, Confirm, LightingMessage, MessageError
from station.core.products import Lighting
from station.core.timing import StageTimes
from station.lighting.irradiance import IRRADIANCE_ROWS, IrradiancePrefilter
from station.lighting.sh9 import sh9_coefficients
from station.lighting.specular import PhongPrefilter
from station.loop.results import RunResult
from station.loop.settings import Settings
from station.loop.telemetry import Telemetry

__all__ = ["LightingCompletion", "MessageSource", "RemoteLightingWorker"]

POLL_S = 0.1
SNAPSHOT_BACKOFF_S = (1.0, 60.0)
"""Site B asks Site A again for a lighting it missed (a confirm named another) after 1 s, then
ever more rarely up to once a minute while it is the same one: each ask makes Site A send its
lighting to every Site B, and a Site B that refuses that lighting would otherwise ask for ever."""


class MessageSource(Protocol):
    """Where Site B's lighting messages come from: Site A's subscriber, or a recording."""

    @property
    def source_id(self) -> str:
        """The source's URI, for messages and the telemetry."""

    @property
    def connected(self) -> bool:
        """Whether Site A is reachable now (a recording: while it plays)."""

    def receive(self, timeout_s: float) -> list[list[Any]]:
        """The messages that came, oldest first; :class:`EndOfStream` once a recording ended."""

    def report(self) -> dict[str, Any]:
        """The connection's counts (connects, disconnects, refused) for the telemetry."""

    def request_snapshot(self) -> None:
        """Ask for the current lighting again (a confirm named a lighting that never came)."""


class LightingCompletion:
    """Makes what this Site B shades with and the message lacks, from the received environment."""

    def __init__(self, settings: Settings) -> None:
        self.material, self.relight = settings.material, settings.relight
        self._prefilters: dict[tuple[int, int], tuple[PhongPrefilter, IrradiancePrefilter]] = {}

    def __call__(self, lighting: Lighting) -> Lighting:
        lights, env, specular = lighting.lights, lighting.env, lighting.specular
        height, width = env.radiance.shape[:2]
        if self._needs_irradiance(lighting):
            lights = replace(lights, irradiance=self._pair(width, height)[1](env.radiance))
        if self._needs_sh9(lighting):
            lights = replace(lights, sh9=sh9_coefficients(env.radiance, env.solid_angle_sr))
        if self._needs_specular(lighting):
            specular = self._pair(width, height)[0](env.radiance, env.sequence)
        if lights is lighting.lights and specular is lighting.specular:
            return lighting
        return replace(lighting, lights=lights, specular=specular)

    def missing(self, lighting: Lighting) -> bool:
        """Whether ``lighting`` lacks a map this site shades with (so :meth:`__call__` has work)."""
        return self._needs_irradiance(lighting) or self._needs_sh9(lighting) or self._needs_specular(lighting)

    def _needs_irradiance(self, lighting: Lighting) -> bool:
        """The irradiance diffuse path without a map of the rows the relight kernel is built for
        (any other size is made again here, so a peer cannot make the shading thread build
        kernels for sizes of its choosing)."""
        received = lighting.lights.irradiance
        wanted = self.relight.diffuse == "irradiance" and self.material.kd > 0
        return wanted and (received is None or received.shape[0] != IRRADIANCE_ROWS)

    def _needs_sh9(self, lighting: Lighting) -> bool:
        return self.relight.diffuse == "sh9" and lighting.lights.sh9 is None

    def _needs_specular(self, lighting: Lighting) -> bool:
        """The prefiltered path without a map of this site's exponent, at the size its own
        prefilter makes for the received environment."""
        if self.relight.specular != "prefiltered" or self.material.ks == 0:
            return False
        received = lighting.specular
        if received is None or received.shininess != self.material.shininess:
            return True
        height, width = lighting.env.radiance.shape[:2]
        return received.radiance.shape[0] != self._pair(width, height)[0].height

    def _pair(self, width: int, height: int) -> tuple[PhongPrefilter, IrradiancePrefilter]:
        """The prefilters for maps of this size, kept for the last size only (a Site A sends one)."""
        key = (width, height)
        if key not in self._prefilters:
            self._prefilters = {
                key: (
                    PhongPrefilter(self.material.shininess, width, height),
                    IrradiancePrefilter(width, height),
                )
            }
        return self._prefilters[key]


class RemoteLightingWorker:
    """The lighting thread of a Site B (:meth:`run`), and what it publishes: :attr:`latest`,
    the exposures it came from, Site A's camera state and the lighting's capture time."""

    def __init__(
        self,
        source: MessageSource,
        settings: Settings,
        times: StageTimes,
        telemetry: Telemetry,
        result: RunResult,
        stop: threading.Event,
        on_lighting: Callable[[Lighting], None],
    ) -> None:
        self.source, self.settings, self.times = source, settings, times
        self.telemetry, self.result, self.stop, self.on_lighting = telemetry, result, stop, on_lighting
        self.complete = LightingCompletion(settings)
        self.latest: Lighting | None = None
        self.exposures: tuple[float, ...] = ()
        self.camera_state = "ok"
        self.lighting_time: float | None = None
        """Epoch seconds of the capture of the bracket the lighting came from (Site A's clock),
        or of the last confirm of it."""
        self.ready = threading.Event()
        self.done = threading.Event()
        self.counts: dict[str, Any] = {
            "received": 0,
            "applied": 0,
            "confirms": 0,
            "duplicates": 0,
            "superseded": 0,
            "snapshots_asked": 0,
            "bytes": 0,
            "rejected": dict.fromkeys(REJECT_REASONS, 0),
        }
        self._session: str | None = None
        self._sequence = -1
        self._heard_at: float | None = None
        self._material_warned: str | None = None
        self._asked_at: float | None = None
        self._asked_for: tuple[str, int] | None = None
        self._ask_every_s = SNAPSHOT_BACKOFF_S[0]
        self._interval_s = 0.0

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                try:
                    messages = self.source.receive(POLL_S)
                except EndOfStream:
                    break
                self._take(messages)
        finally:
            self.done.set()

    def wait_for_first(self, failed: Callable[[], bool]) -> None:
        """Return once a lighting came (or ``failed()``, or a stop); else say why not."""
        timeout = self.settings.run.first_lighting_timeout_s
        deadline = time.perf_counter() + timeout
        while not self.ready.wait(0.05):
            if failed() or self.stop.is_set():
                return
            source = self.source.source_id
            if self.done.is_set():
                raise StationError(f"{source} ended before it sent a usable lighting")
            if time.perf_counter() > deadline:
                heard = "it is not reachable" if not self.source.connected else "nothing usable came"
                raise StationError(
                    f"no lighting from {source} in {timeout:.0f} s ({heard}); is station publish "
                    "running there, and do the keys match?"
                )

    def current(self) -> Lighting:
        if self.latest is None:
            raise RuntimeError("no lighting has come from Site A yet")
        return self.latest

    def stale(self, after_s: float) -> bool:
        """Whether the lighting shown is stale: Site A unreachable, or silent for ``after_s`` or
        three of its own bracket intervals, whichever is longer."""
        heard = self._heard_at
        silence = max(after_s, 3.0 * self._interval_s)
        return heard is not None and (not self.source.connected or time.monotonic() - heard > silence)

    def report(self) -> dict[str, Any]:
        """Where the lighting comes from and what came, for the telemetry and the summary."""
        return {
            "source": self.source.source_id,
            "connected": self.source.connected,
            "session": self._session,
            "sequence": None if self._sequence < 0 else self._sequence,
            **self.counts,
            "rejected": dict(self.counts["rejected"]),
            **self.source.report(),
        }

    def _take(self, messages: list[list[Any]]) -> None:
        """Apply the newest good lighting among ``messages`` (an older one only when every newer
        one is refused) and the confirms after it; the rest were superseded."""
        lightings = [i for i, frames in enumerate(messages) if frames and _kind(frames) == "lighting"]
        applied = None
        for index in reversed(lightings):
            if self._handle(messages[index]):
                applied = index
                break
        for index, frames in enumerate(messages):
            self.counts["received"] += 1
            if applied is not None and index < applied:
                self.counts["superseded"] += 1
            elif index not in lightings:
                self._handle(frames)

    def _handle(self, frames: list[Any]) -> bool:
        """Decode and take one message; True when it was a lighting now shown."""
        try:
            message = decode([_buffer(frame) for frame in frames], self.settings.sites.max_message_bytes)
            self.counts["bytes"] += message.nbytes
            if isinstance(message, Confirm):
                self._confirm(message)
                return False
            self._apply(message)
            return True
        except MessageError as error:
            self._reject(error.reason, str(error))
            return False

    def _apply(self, message: LightingMessage) -> None:
        origin = message.origin
        if origin.session == self._session:
            if origin.sequence == self._sequence:
                self.counts["duplicates"] += 1
                self._heard()
                return
            if origin.sequence < self._sequence:
                raise MessageError(
                    "sequence",
                    f"lighting {origin.sequence} from {origin.site} is older than the {self._sequence} "
                    "already shown",
                )
        self._check_material(message)
        lighting = message.lighting
        if self.complete.missing(lighting):
            try:
                lighting = self.times.run("complete", lambda: self.complete(message.lighting))
            except StationError as error:
                raise MessageError("values", f"a lighting Site B could not complete: {error}") from None
        self._session, self._sequence = origin.session, origin.sequence
        self.latest = lighting
        self.exposures, self.camera_state = origin.exposures_s, origin.camera
        self.lighting_time, self._interval_s = origin.captured_s, origin.interval_s
        self._asked_for = None
        self.counts["applied"] += 1
        self.result.lighting_updates += 1
        self._heard()
        for reason in REJECT_REASONS:
            self.telemetry.resolve(f"site A {reason}")
        self.on_lighting(lighting)
        self.ready.set()

    def _confirm(self, message: Confirm) -> None:
        origin = message.origin
        if origin.session != self._session or origin.sequence != self._sequence:
            self._missed((origin.session, origin.sequence))  # a confirm of a lighting never got
            return
        self.counts["confirms"] += 1
        self.result.lighting_reused += 1
        self.result.lighting_updates += 1
        self.lighting_time, self.camera_state = origin.captured_s, origin.camera
        self._interval_s = origin.interval_s
        self.exposures = origin.exposures_s
        self._heard()

    def _missed(self, wanted: tuple[str, int]) -> None:
        """Ask Site A again for the lighting ``wanted`` (session, sequence), backing off."""
        now = time.monotonic()
        if wanted != self._asked_for:
            self._asked_for, self._ask_every_s = wanted, SNAPSHOT_BACKOFF_S[0]
            if self._asked_at is not None and now - self._asked_at < SNAPSHOT_BACKOFF_S[0]:
                return
        elif self._asked_at is not None and now - self._asked_at < self._ask_every_s:
            return
        else:
            self._ask_every_s = min(2 * self._ask_every_s, SNAPSHOT_BACKOFF_S[1])
        self._asked_at = now
        self.counts["snapshots_asked"] += 1
        self.source.request_snapshot()

    def _heard(self) -> None:
        self._heard_at = time.monotonic()

    def _reject(self, reason: str, text: str) -> None:
        self.counts["rejected"][reason] += 1
        self.telemetry.warn(
            f"dropped a lighting message from {self.source.source_id}: {text}; the last good lighting stays",
            key=f"site A {reason}",
        )

    def _check_material(self, message: LightingMessage) -> None:
        """Warn once per session when Site A culled its lights for another material."""
        ours = asdict(self.settings.material)
        theirs = {key: message.material.get(key) for key in ours}
        if theirs == ours or self._material_warned == message.origin.session:
            return
        self._material_warned = message.origin.session
        self.telemetry.warn(
            f"Site A culled its lights for the material {json.dumps(theirs)}, and this Site B shades "
            f"{json.dumps(ours)}: lights it dropped may show here; give both sites the same [material]"
        )


def _kind(frames: list[Any]) -> str | None:
    return header_kind(_buffer(frames[0]))


def _buffer(frame: Any) -> Any:
    """A received frame's bytes without a copy (a zmq.Frame's buffer, or bytes as they are)."""
    return getattr(frame, "buffer", frame)
