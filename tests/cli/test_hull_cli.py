"""station fake-rig, station hull and station run --subject hull://: a rig folder in, a depth
folder out that files:// reads back, and one sentence with exit code 2 for a bad rig."""

from __future__ import annotations

import json

import numpy as np

from station.cli import main
from station.drivers.sources import open_subject
from tests.conftest import run_station

SMALL = "?width=160&height=120&virtual_size=128&motion=0"


def test_a_fake_rig_folder_becomes_a_depth_folder(tmp_path, capsys):
    rig = tmp_path / "rig"
    assert main(["fake-rig", "--views", "4", "--captures", "2", "--out", str(rig)]) == 0
    assert (rig / "rig.json").is_file() and len(list((rig / "cam03").glob("0*.png"))) == 2
    out = tmp_path / "hull"
    assert main(["hull", "--rig", str(rig / "rig.json"), "--out", str(out), "--capture", "1"]) == 0
    said = capsys.readouterr().out
    assert "hull of capture 1 from 4 views" in said and "depth" in said
    assert sorted(p.name for p in out.iterdir()) == [
        "000001.png",
        "000001_depth.exr",
        "000001_mask.png",
        "camera.xml",
    ]
    frame = open_subject(f"files://{out}").read()
    assert frame.intrinsics.width == 512 and 0.05 < frame.mask.mean() < 0.6
    assert np.nanmin(frame.depth_m) > 0.9 and np.nanmax(frame.depth_m) < 1.7


def test_station_run_relights_the_hull_live(tmp_path):
    result = run_station(
        [
            "run",
            "--subject",
            f"hull://fake{SMALL}&views=4",
            "--camera",
            "replay://fixtures/demo",
            "--wall",
            "null:",
            "--frames",
            "2",
        ]
    )
    assert result.returncode == 0, result.stderr
    assert "2 relit" in result.stdout


def test_a_bad_rig_is_one_sentence_and_exit_code_2(tmp_path):
    rig = tmp_path / "rig"
    assert main(["fake-rig", "--views", "4", "--captures", "1", "--out", str(rig)]) == 0
    data = json.loads((rig / "rig.json").read_text())
    data["cameras"][0]["R"] = [[0, 0, 0], [0, 1, 0], [0, 0, 1]]
    (rig / "rig.json").write_text(json.dumps(data))
    result = run_station(["hull", "--rig", str(rig / "rig.json"), "--out", str(tmp_path / "out")])
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "R is singular" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "out").exists()


def test_a_capture_past_the_end_and_a_path_with_a_space(tmp_path):
    rig = tmp_path / "a rig"
    assert main(["fake-rig", "--views", "4", "--captures", "1", "--out", str(rig)]) == 0
    result = run_station(
        ["hull", "--rig", str(rig / "rig.json"), "--out", str(tmp_path / "o"), "--capture", "5"]
    )
    assert result.returncode == 2 and "fewer than 6 captures" in result.stderr
    assert main(["hull", "--rig", str(rig / "rig.json"), "--out", str(tmp_path / "o")]) == 0
