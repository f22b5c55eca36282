"""Site B's lighting thread on scripted messages: the newest good lighting is applied (completed
for this site's material), each bad one is dropped, counted and warned of once, and the lighting
is stale while Site A is away or silent."""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from dataclasses import asdict, replace
from itertools import pairwise
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from station.core.envmap import latlong_solid_angles
from station.core.errors import EndOfStream, StationError
from station.core.lighting_decode import decode
from station.core.lighting_message import Origin, encode_confirm, encode_lighting, message_bytes
from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import EnvironmentMap, Lighting, SpecularMap
from station.lighting.irradiance import IRRADIANCE_ROWS, IrradiancePrefilter
from station.lighting.specular import PhongPrefilter
from station.loop.pipeline import WarmStageTimes
from station.loop.results import RunResult
from station.loop.settings import Settings, SitesSettings
from station.loop.sites import remote_worker
from station.loop.sites.remote_worker import RemoteLightingWorker
from station.loop.telemetry import Telemetry

MATERIAL = asdict(Material())
HEIGHT = 16


class ScriptedSource:
    """A :class:`~station.loop.sites.remote_worker.MessageSource` that hands out scripted batches,
    then ends (so :meth:`RemoteLightingWorker.run` returns)."""

    source_id = "tcp://site-a.test:5556"

    def __init__(self) -> None:
        self.batches: deque[list[list[Any]]] = deque()
        self.connected = True
        self.snapshots_asked = 0

    def receive(self, timeout_s: float) -> list[list[Any]]:
        if not self.batches:
            raise EndOfStream
        return self.batches.popleft()

    def report(self) -> dict[str, Any]:
        return {"connects": 1, "disconnects": 0, "refused": 0}

    def request_snapshot(self) -> None:
        self.snapshots_asked += 1


class Site:
    """A worker on a scripted source, and the lightings it handed on."""

    def __init__(self, settings: Settings | None = None) -> None:
        self.source = ScriptedSource()
        self.telemetry, self.result, self.applied = Telemetry(None), RunResult(), []
        self.worker = RemoteLightingWorker(
            self.source,
            settings or Settings(),
            WarmStageTimes(),
            self.telemetry,
            self.result,
            threading.Event(),
            self.applied.append,
        )

    def feed(self, *batches: list[list[Any]]) -> None:
        """Run the worker over ``batches``, each one receive's messages."""
        self.source.batches.extend(batches)
        self.worker.run()

    def send(self, *messages: list[Any]) -> None:
        """Run the worker over ``messages``, each arriving alone."""
        self.feed(*([message] for message in messages))

    @property
    def rejected(self) -> dict[str, int]:
        return self.worker.report()["rejected"]


def _lighting(seed: int, *, shininess: float | None = 20.0, irradiance: bool = True) -> Lighting:
    rng = np.random.default_rng(seed)
    radiance = rng.uniform(0.0, 2.0, (HEIGHT, 2 * HEIGHT, 3)).astype(np.float32)
    radiance[2, 5] = 50.0  # a sun
    env = EnvironmentMap(
        radiance, np.ones((HEIGHT, 2 * HEIGHT), bool), latlong_solid_angles(2 * HEIGHT, HEIGHT), seed
    )
    received_irradiance = rng.uniform(0.0, 1.0, (IRRADIANCE_ROWS, 2 * IRRADIANCE_ROWS, 3)).astype(np.float32)
    lights = LightSet(
        np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
        rng.uniform(0.0, 1.0, (2, 3)),
        np.full(2, 0.05),
        np.full(3, 0.1),
        sequence=seed,
        irradiance=received_irradiance if irradiance else None,
    )
    specular = None
    if shininess is not None:  # of the size Site B's own prefilter makes, as Site A's is
        rows = PhongPrefilter(shininess, 2 * HEIGHT, HEIGHT).height
        specular_map = rng.uniform(0.0, 1.0, (rows, 2 * rows, 3)).astype(np.float32)
        specular = SpecularMap(specular_map, shininess, seed)
    return Lighting(hdr=None, env=env, lights=lights, specular=specular)


def _origin(sequence: int, session: str = "s1", captured_s: float | None = None, camera: str = "ok"):
    captured = 1.7e9 + sequence if captured_s is None else captured_s
    return Origin("site-a", session, sequence, captured, "calib", camera, (0.001, 0.01))


def _message(sequence: int, session: str = "s1", *, captured_s: float | None = None, **options: Any) -> list:
    """A lighting message as a socket delivers it (frames of bytes)."""
    payload, material = options.pop("payload", "maps"), options.pop("material", MATERIAL)
    origin = _origin(sequence, session, captured_s)
    frames = encode_lighting(_lighting(sequence, **options), origin, material=material, payload=payload)
    return [bytes(memoryview(frame)) for frame in frames]


def _confirm(sequence: int, session: str = "s1", captured_s: float = 0.0, camera: str = "ok") -> list:
    return encode_confirm(_origin(sequence, session, captured_s, camera))


def _header_changed(frames: list[bytes], **fields: Any) -> list[bytes]:
    header = json.loads(frames[0])
    header.update(fields)
    return [json.dumps(header).encode(), *frames[1:]]


def _nan_power(frames: list[bytes]) -> list[bytes]:
    header = json.loads(frames[0])
    index = [entry["name"] for entry in header["arrays"]].index("power_rgb") + 1
    power = np.frombuffer(frames[index], "<f8").copy()
    power[1] = np.nan
    return [*frames[:index], power.tobytes(), *frames[index + 1 :]]


def _same_lighting(ours: Lighting, theirs: Lighting) -> bool:
    return np.array_equal(ours.env.radiance, theirs.env.radiance) and np.array_equal(
        ours.lights.power_rgb, theirs.lights.power_rgb
    )


def test_the_first_good_lighting_is_applied_and_handed_on():
    site = Site()
    assert not site.worker.ready.is_set()
    with pytest.raises(RuntimeError):
        site.worker.current()
    message = _message(5, captured_s=123.0)
    site.send(message)
    worker = site.worker
    assert worker.ready.is_set() and worker.done.is_set()
    assert len(site.applied) == 1 and site.applied[0] is worker.latest is worker.current()
    assert _same_lighting(worker.latest, decode(message).lighting)
    assert worker.lighting_time == 123.0 and worker.exposures == (0.001, 0.01) and worker.camera_state == "ok"
    report = worker.report()
    assert report["session"] == "s1" and report["sequence"] == 5 and report["applied"] == 1
    assert report["received"] == 1 and report["bytes"] == message_bytes(message)
    assert report["source"] == ScriptedSource.source_id and report["connects"] == 1
    assert site.result.lighting_updates == 1 and site.telemetry.warning_count == 0


def test_each_bad_message_is_dropped_counted_and_warned_of_once(caplog):
    good = _message(5)
    too_large = encode_lighting(_lighting(9), _origin(9), material=MATERIAL, maps_dtype="float32")
    limit = message_bytes(good) + 1024
    assert message_bytes(too_large) > limit
    site = Site(Settings(sites=SitesSettings(max_message_bytes=limit)))
    bad = {
        "header": [b"not a header"],
        "format": _header_changed(_message(6), format="station-lights"),
        "version": _header_changed(_message(6), version=9),
        "kind": _header_changed(_message(6), kind="gossip"),
        "arrays": [*_message(6)[:-1], _message(6)[-1][:-1]],
        "size": too_large,
        "values": _nan_power(_message(6)),
        "sequence": _message(4),
    }
    caplog.set_level(logging.WARNING)
    site.send(good)
    first = site.worker.latest
    for message in bad.values():
        site.send(message, message)
    assert site.rejected == dict.fromkeys(bad, 2)
    assert site.telemetry.warning_count == len(bad)  # once per reason
    warnings = [record.getMessage() for record in caplog.records if record.levelno == logging.WARNING]
    assert len(warnings) == len(bad)
    assert all(ScriptedSource.source_id in text and "last good lighting stays" in text for text in warnings)
    assert site.worker.latest is first and site.applied == [first]
    assert site.worker.report()["sequence"] == 5
    site.send(_message(6), [b"not a header"])  # a good one ends each incident: warned again
    assert site.telemetry.warning_count == len(bad) + 1 and site.rejected["header"] == 3


def _forged_listing(frames: list[bytes]) -> list[bytes]:
    """A header whose first array is named by a list, not a string."""
    header = json.loads(frames[0])
    header["arrays"][0]["name"] = ["directions"]
    return [json.dumps(header).encode(), *frames[1:]]


@pytest.mark.parametrize(
    "forged, reason",
    [
        (lambda: _forged_listing(_message(6)), "arrays"),
        (lambda: [b'{"format": ' + b"7" * 5000 + b"}"], "header"),
        (lambda: _header_changed(_message(6), captured=10**400), "header"),
    ],
    ids=["an array named by a list", "an integer of 5000 digits", "a time past a float's range"],
)
def test_a_forged_header_does_not_stop_the_lighting_thread(forged, reason):
    """Whatever a peer sends is a rejection: the thread goes on to the next good lighting."""
    site = Site()
    site.send(_message(5), forged(), _message(7))
    assert site.rejected[reason] == 1
    assert site.worker.report()["sequence"] == 7 and len(site.applied) == 2


def test_an_empty_message_is_a_header_rejection():
    site = Site()
    site.send(_message(1), [])
    assert site.rejected["header"] == 1 and site.worker.report()["applied"] == 1


def test_an_older_sequence_is_refused_and_the_same_one_is_a_duplicate():
    site = Site()
    site.send(_message(5))
    site.send(_message(3))
    assert site.rejected["sequence"] == 1 and site.telemetry.warning_count == 1
    site.send(_message(5))
    report = site.worker.report()
    assert report["duplicates"] == 1 and report["applied"] == 1 and site.telemetry.warning_count == 1
    assert len(site.applied) == 1


def test_a_new_session_starts_again_at_sequence_one():
    site = Site()
    site.send(_message(40, "s1"), _message(1, "s2"))
    report = site.worker.report()
    assert report["applied"] == 2 and report["session"] == "s2" and report["sequence"] == 1
    assert sum(report["rejected"].values()) == 0
    site.send(_message(39, "s1"))  # the old session's next: a new session again, not an old sequence
    assert site.worker.report()["session"] == "s1"


def test_a_confirm_refreshes_the_time_of_the_current_lighting_only():
    site = Site()
    site.send(_message(5, captured_s=100.0))
    worker = site.worker
    site.send(_confirm(5, captured_s=200.0, camera="away"))
    assert worker.lighting_time == 200.0 and worker.camera_state == "away"
    assert worker.report()["confirms"] == 1 and site.result.lighting_reused == 1
    site.send(_confirm(4, captured_s=300.0), _confirm(5, "s2", 400.0), _confirm(6, captured_s=500.0))
    assert worker.lighting_time == 200.0 and worker.camera_state == "away"
    assert worker.report()["confirms"] == 1 and len(site.applied) == 1
    # A confirm of a lighting it never got: Site B asks Site A again, at most once a second.
    assert site.source.snapshots_asked == 1 == worker.report()["snapshots_asked"]
    site.feed([_message(6, captured_s=600.0), _confirm(6, captured_s=700.0)])
    assert worker.lighting_time == 700.0 and worker.report()["confirms"] == 2
    assert worker.report()["superseded"] == 0


def test_only_the_newest_lighting_of_a_batch_is_applied():
    site = Site()
    newest = _message(3)
    site.feed([_message(1), _message(2), newest])
    report = site.worker.report()
    assert report["received"] == 3 and report["superseded"] == 2 and report["applied"] == 1
    assert report["sequence"] == 3 and len(site.applied) == 1
    assert _same_lighting(site.applied[0], decode(newest).lighting)


def test_an_env_payload_is_completed_for_this_site_b():
    """Settings() shade with the irradiance map and the prefiltered specular map: Site B makes
    both from the received environment, as the prefilters make them."""
    site = Site()
    message = _message(2, payload="env")
    received = decode(message).lighting
    assert received.lights.irradiance is None and received.specular is None
    site.send(message)
    applied = site.worker.latest
    env = received.env.radiance
    shininess = Material().shininess
    assert np.array_equal(applied.lights.irradiance, IrradiancePrefilter(2 * HEIGHT, HEIGHT)(env))
    expected = PhongPrefilter(shininess, 2 * HEIGHT, HEIGHT)(env, received.env.sequence)
    assert applied.specular.shininess == shininess
    assert np.array_equal(applied.specular.radiance, expected.radiance)
    assert np.array_equal(applied.env.radiance, env) and applied.captured_s == received.captured_s
    assert "complete" in site.worker.times.first_ms


def test_a_specular_map_of_another_exponent_is_rebuilt():
    site = Site()
    message = _message(2, shininess=50.0)
    received = decode(message).lighting
    site.send(message)
    applied = site.worker.latest
    env = received.env.radiance
    expected = PhongPrefilter(Material().shininess, 2 * HEIGHT, HEIGHT)(env, received.env.sequence)
    assert applied.specular.shininess == Material().shininess
    assert np.array_equal(applied.specular.radiance, expected.radiance)
    assert np.array_equal(applied.lights.irradiance, received.lights.irradiance)  # as received


def test_a_lighting_with_every_map_this_site_shades_with_is_not_completed():
    site = Site()
    message = _message(2)
    site.send(message)
    received, applied = decode(message).lighting, site.worker.latest
    assert np.array_equal(applied.specular.radiance, received.specular.radiance)
    assert np.array_equal(applied.lights.irradiance, received.lights.irradiance)
    assert "complete" not in site.worker.times.first_ms


def test_another_material_at_site_a_is_warned_of_once_per_session():
    site = Site()
    other = {**MATERIAL, "shininess": 5.0}
    site.send(_message(1, material=other), _message(2, material=other))
    assert site.telemetry.warning_count == 1 and site.worker.report()["applied"] == 2
    site.send(_message(1, "s2", material=other))
    assert site.telemetry.warning_count == 2


def test_the_lighting_is_stale_while_site_a_is_away_or_silent(monkeypatch):
    now = [1000.0]
    monkeypatch.setattr(
        remote_worker, "time", SimpleNamespace(monotonic=lambda: now[0], perf_counter=time.perf_counter)
    )
    site = Site()
    worker, source = site.worker, site.source
    assert not worker.stale(3.0)  # nothing shown yet
    site.send(_message(1))
    assert not worker.stale(3.0)
    source.connected = False
    assert worker.stale(3.0) and not worker.report()["connected"]
    source.connected = True
    assert not worker.stale(3.0)
    now[0] += 3.5
    assert worker.stale(3.0) and not worker.stale(10.0)
    site.send([b"not a header"], _confirm(1, "s2"))  # neither is a word from the lighting shown
    assert worker.stale(3.0)
    site.send(_confirm(1))
    assert not worker.stale(3.0)
    now[0] += 3.5
    site.send(_message(1))  # the same lighting again (a late joiner's snapshot) is a word too
    assert not worker.stale(3.0)
    now[0] += 3.5
    assert worker.stale(3.0)
    site.send(_message(2))
    assert not worker.stale(3.0)


def test_a_source_that_ends_without_a_usable_lighting_is_said_in_a_sentence():
    site = Site()
    site.send([b"junk"])
    with pytest.raises(StationError, match="ended before it sent a usable lighting"):
        site.worker.wait_for_first(lambda: False)


def test_a_refused_newest_lighting_falls_back_to_the_one_before_it_in_the_batch():
    """A backlog [L6, L7] whose L7 is refused still shows L6, not the lighting before them."""
    site = Site()
    site.send(_message(5))
    truncated = _message(7)
    truncated[-1] = truncated[-1][:-1]
    site.feed([_message(6), truncated])
    report = site.worker.report()
    assert report["sequence"] == 6 and report["rejected"]["arrays"] == 1
    assert report["superseded"] == 0 and report["applied"] == 2


def test_received_maps_of_another_size_are_made_again_at_the_size_the_kernels_take():
    """An irradiance map of 8 rows (the relight kernel is built for 48) or a specular map of
    another size than this site's prefilter makes would make the shading thread build kernels
    for sizes a peer chose: both are made again from the received environment."""
    site = Site()
    lighting = _lighting(3)
    assert lighting.specular is not None
    odd = replace(
        lighting,
        lights=replace(lighting.lights, irradiance=np.ones((8, 16, 3), np.float32)),
        specular=replace(lighting.specular, radiance=np.ones((8, 16, 3), np.float32)),
    )
    site.send([bytes(memoryview(f)) for f in encode_lighting(odd, _origin(3), material=MATERIAL)])
    applied = site.worker.latest
    assert applied.lights.irradiance.shape == (IRRADIANCE_ROWS, 2 * IRRADIANCE_ROWS, 3)
    assert applied.specular.radiance.shape[0] == PhongPrefilter(20.0, 2 * HEIGHT, HEIGHT).height
    assert "complete" in site.worker.times.first_ms


def _clock(monkeypatch) -> list[float]:
    """A monotonic clock the test moves, patched into the worker's module only."""
    now = [100.0]
    clock = SimpleNamespace(monotonic=lambda: now[0], perf_counter=time.perf_counter, time=time.time)
    monkeypatch.setattr(remote_worker, "time", clock)
    return now


def test_a_missed_lighting_is_asked_for_again_ever_more_rarely(monkeypatch):
    """Each ask makes Site A send its lighting to every Site B: a Site B that keeps missing (or
    refusing) the same one asks after 1 s, 2 s, 4 s ... not once a second for ever."""
    now = _clock(monkeypatch)
    site = Site()
    site.send(_message(5))
    asked = []
    for _ in range(80):  # a confirm of lighting 6, which never came, every 0.25 s for 20 s
        now[0] += 0.25
        site.send(_confirm(6))
        asked.append(site.source.snapshots_asked)
    times = [0.25 * (i + 1) for i, n in enumerate(asked) if i == 0 or n != asked[i - 1]]
    assert asked[-1] == 5  # at 0.25 s, then 1, 2, 4 and 8 s later (15.25 s); the next is due at 31
    assert [round(b - a, 2) for a, b in pairwise(times)] == [1.0, 2.0, 4.0, 8.0]
    site.send(_message(6))  # it came: a later miss starts again at 1 s
    now[0] += 0.25
    site.send(_confirm(7))
    assert site.source.snapshots_asked == 6


def test_a_site_a_that_brackets_rarely_is_not_stale_between_its_brackets(monkeypatch):
    """Site A says its bracket interval: a silence of up to three of them is normal."""
    now = _clock(monkeypatch)
    site = Site()
    frames = encode_lighting(_lighting(1), replace(_origin(1), interval_s=5.0), material=MATERIAL)
    site.send([bytes(memoryview(frame)) for frame in frames])
    now[0] += 12.0
    assert not site.worker.stale(3.0)
    now[0] += 4.0
    assert site.worker.stale(3.0)
