"""Start-up apart from warm frames: what the loop's result, summary and telemetry say of each."""

import json
import threading

import pytest

from station.drivers.sources import open_camera, open_subject
from station.loop.pipeline import WarmStageTimes
from station.loop.results import STARTUP_STEPS, RunResult
from station.loop.telemetry import Telemetry
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT
from tests.loop.test_live import RecordingWall, _loop


def test_warm_stage_times_keep_each_stages_first_run_apart():
    times = WarmStageTimes()
    for name, ms in [
        ("merge", 900.0),
        ("relight", 50.0),
        ("merge", 10.0),
        ("relight", 2.0),
        ("relight", 4.0),
    ]:
        times.add(name, ms)
    assert times.first_ms == {"merge": 900.0, "relight": 50.0}
    assert times.medians() == {"merge": 10.0, "relight": 3.0}
    times.add("lights", 70.0)  # run once: no warm median yet
    assert "lights" not in times.medians() and times.first_ms["lights"] == 70.0


def test_fps_and_medians_count_warm_frames_and_start_up_is_apart(tmp_path):
    wall = RecordingWall()
    telemetry = Telemetry(tmp_path / "telemetry.jsonl", period_s=0.05)
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        # One lighting update in the run: its merge is start-up, with no warm median.
        loop = _loop(camera, subject, [wall], telemetry, frames=30, lighting_interval_s=60)
        result = loop.run()
    telemetry.close()
    assert result.frames == 30 and result.warm_frames == 29 and result.lighting_updates == 1
    assert result.fps == pytest.approx(29 / result.warm_s)
    assert set(result.startup) == {"first_lighting", "first_frame", "total"}  # no session: no open step
    assert result.startup_s == pytest.approx(
        result.startup["first_lighting"] + result.startup["first_frame"], abs=0.05
    )
    assert result.elapsed_s >= result.startup_s + result.warm_s
    assert "merge" not in result.stage_ms and "merge" in result.first_ms
    assert {"normals", "relight"} <= set(result.stage_ms) and {"normals", "relight"} <= set(result.first_ms)
    summary = result.summary()
    assert summary["format"] == "station-run-summary" and summary["version"] == 1
    assert summary["startup_s"] == round(result.startup_s, 3) and summary["warm_frames"] == 29
    assert summary["first_ms"]["merge"] > 0 and "merge" not in summary["stage_ms"]
    records = [json.loads(line) for line in (tmp_path / "telemetry.jsonl").read_text().splitlines()]
    assert records and all(r["format"] == "station-telemetry" and r["version"] == 1 for r in records)
    assert all(r["warm"] and r["startup_s"] == round(result.startup_s, 3) for r in records)
    assert wall.stat_records == records  # the walls get the very records written


def test_the_wall_hears_when_the_lighting_was_made_or_confirmed():
    wall = RecordingWall()
    telemetry = Telemetry(period_s=0.05)
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(camera, subject, [wall], telemetry, frames=400, lighting_interval_s=0.1)
        result = loop.run()
    records = wall.stat_records
    assert result.lighting_reused >= 1  # a still scene: later brackets only confirm the lighting
    times = [r["lighting_time"] for r in records]
    assert (
        all(isinstance(t, float) for t in times)
        and len(set(times)) > result.lighting_updates - result.lighting_reused
    )
    for record in records:
        assert record["lighting_age_s"] == pytest.approx(record["time"] - record["lighting_time"], abs=0.05)
        assert record["camera"] == "ok" and record["lighting_stale"] is False


def test_seconds_count_from_the_end_of_start_up():
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        result = _loop(camera, subject, [RecordingWall()], seconds=0.5).run()
    assert result.warm_s >= 0.5 and result.warm_frames >= 1 and not result.interrupted


def test_recording_walls_take_only_the_first_frames_when_told():
    recording, live = RecordingWall("recording:"), RecordingWall("live:")
    recording.records_every_frame = True
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        result = _loop(camera, subject, [recording, live], frames=12, record_frames=4).run()
    assert [f.index for f in recording.frames] == [0, 1, 2, 3]
    assert len(live.frames) + result.dropped["live:"] == 12
    assert result.shown == {"recording:": 4, "live:": len(live.frames)}


def test_a_stop_says_why_and_the_summary_reads_in_aligned_lines():
    with open_camera(SMALL_CAMERA) as camera, open_subject(SMALL_SUBJECT) as subject:
        loop = _loop(camera, subject, [RecordingWall()])
        threading.Timer(1.0, loop.stop, args=("interrupt",)).start()
        result = loop.run()
    assert result.stopped_by == "interrupt" and result.summary()["interrupted"] is True
    lines = result.describe({"summary": "out/summary.json"}).splitlines()
    assert lines[0].startswith("start-up ") and " s (" in lines[0] and "first frame" in lines[0]
    assert lines[1].startswith("warm ") and "fps" in lines[1]
    assert lines[-1].split() == ["summary", "out/summary.json"]
    column = len("first runs (ms)") + 2  # the longest name, two spaces: every value starts here
    assert all(line[column - 2 : column] == "  " and line[column] != " " for line in lines)


def test_a_run_that_never_relit_says_so():
    text = RunResult().describe()
    assert "not finished" in text.splitlines()[0]
    assert list(STARTUP_STEPS) == ["open", "tables", "stages", "first_lighting", "first_frame"]
