"""``station publish`` on its own: what it prints and the summary it writes."""

import json

from tests.conftest import SMALL_CAMERA, run_station


def test_station_publish_says_where_it_listens_and_sums_up_what_it_sent(tmp_path):
    summary = tmp_path / "publish.json"
    result = run_station(
        [
            *("publish", "--camera", SMALL_CAMERA, "--bind", "tcp://127.0.0.1:0"),
            *("--interval", "0.2", "--seconds", "2", "--summary", str(summary)),
        ]
    )
    assert result.returncode == 0, result.stderr
    first = result.stdout.splitlines()[0]
    assert first.startswith("publishing on tcp://127.0.0.1:") and not first.endswith(":0")
    data = json.loads(summary.read_text())
    assert data["format"] == "station-publish-summary" and data["version"] == 1
    assert data["address"] == first.split()[-1] and len(data["session"]) == 16
    assert data["lightings"] >= 1 and data["lightings"] + data["confirms"] >= 3  # ~10 brackets in 2 s
    assert data["bytes_per_lighting"] > 1000 and data["publisher"]["sent"] >= data["lightings"]
    assert {"merge", "unwrap", "lights"} <= set(data["first_ms"]) and not data["interrupted"]
    assert {"capture", "merge", "unwrap"} <= set(data["stage_ms"])  # warm: every bracket has them
    assert "lightings (" in result.stdout and "Traceback" not in result.stderr
