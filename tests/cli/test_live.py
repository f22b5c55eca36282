"""``station run`` and ``station demo`` as a user meets them: start-up and warm speed first on
stdout, the web wall's address there too, every wall kind in the help, Ctrl-C's exit code."""

import json
import re
import signal

from station.cli import main
from station.walls import WALLS
from tests.conftest import run_on_fakes, run_station, start_station_until


def test_run_help_lists_every_wall_kind():
    done = run_station(["run", "--help"])
    assert done.returncode == 0
    text = " ".join(done.stdout.split())
    for kind in WALLS:
        assert f"{kind}:" in text, kind


def test_run_ends_with_a_readable_summary_and_the_web_walls_address_on_stdout(tmp_path, capsys):
    summary = tmp_path / "summary.json"
    argv = [*run_on_fakes("null:", "http://127.0.0.1:0"), "--frames", "3", "--summary", str(summary)]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/", out[0]), out
    assert out[1].startswith("start-up ") and out[2].startswith("warm ") and "fps" in out[2]
    assert out[-1].split() == ["summary", str(summary)]
    assert not any("{" in line for line in out)  # no dict repr
    data = json.loads(summary.read_text())
    assert data["format"] == "station-run-summary" and data["frames"] == 3 and data["warm_frames"] == 2
    assert data["startup_s"] > 0 and set(data["startup_steps_s"]) >= {"open", "tables", "first_frame"}


def test_demo_records_the_first_pass_and_reports_a_warm_fps(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--seconds", "0.5"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("start-up ") and out[1].startswith("warm ")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(list((tmp_path / "frames").glob("*.png"))) == 4  # the fixture's four subject frames
    assert summary["frames"] > 4 and summary["warm_s"] >= 0.5 and summary["fps"] > 0
    assert summary["shown"][f"files:{tmp_path / 'frames'}"] == 4 and summary["startup_s"] > 0


def test_ctrl_c_finalises_the_outputs_and_exits_130(tmp_path):
    folder, summary = tmp_path / "frames", tmp_path / "summary.json"
    process = start_station_until(
        [*run_on_fakes(f"files:{folder}?exr=0"), "--summary", str(summary)], folder, count=3
    )
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "Traceback" not in err and "stopped by interrupt" in out
    data = json.loads(summary.read_text())
    assert data["interrupted"] is True
    assert len(list(folder.glob("frame_*.png"))) == data["frames"] == data["shown"][f"files:{folder}"]
