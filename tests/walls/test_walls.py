"""Wall outputs: files, video (H.264 decoded back with PyAV), the projector window (SDL's dummy
driver), environment faces and their labels, and SIGTERM finalising them. The web wall is
tested in test_http.py."""

from __future__ import annotations

import json
import logging
import signal
import time
from pathlib import Path
from types import SimpleNamespace

import av
import numpy as np
import pytest

from station.core.errors import StationError
from station.core.imageio import read_image
from station.drivers.environments import load_environment
from station.walls import WallFrame, open_wall, video
from station.walls.probe_view import CUBE_FACES, environment_faces, parse_wall_directions
from tests.conftest import run_on_fakes, start_station_until


def _frame(index: int, size: int = 64) -> WallFrame:
    rng = np.random.default_rng(index)
    linear = rng.random((size, size, 3), dtype=np.float32)
    srgb8 = np.rint(linear * 255).astype(np.uint8)
    return WallFrame(index, linear, srgb8, np.ones((size, size), bool), index, time.perf_counter())


@pytest.mark.parametrize(
    "uri, sentence",
    [
        ("video:out.gif", "writes .mp4"),
        ("video:out.mp4?fps=-1", "must be positive"),
        ("http://127.0.0.1", "host:port"),
        ("http://127.0.0.1:80?x=1", "no option 'x'"),
        ("files:", "needs a folder"),
        ("null:x", "takes no folder"),
        ("window:?display=x", "not a whole number"),
        ("tv:", "is not one of"),
    ],
)
def test_bad_wall_uris_get_one_sentence(uri, sentence, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(StationError, match=sentence):
        open_wall(uri)


def _decoded(path: Path) -> tuple[str, str, list[np.ndarray], float]:
    """Codec name, pixel format, the frames (RGB) and the frame rate of a video, read by PyAV."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(stream)]
        return stream.codec_context.name, stream.codec_context.pix_fmt, frames, float(stream.average_rate)


def _flat_frame(index: int, height: int, width: int) -> WallFrame:
    """A frame of one grey level (10 per index), which any codec keeps to within a level or two."""
    srgb8 = np.full((height, width, 3), 10 * index + 20, np.uint8)
    return WallFrame(index, srgb8 / 255.0, srgb8, np.ones((height, width), bool), index, time.perf_counter())


@pytest.mark.parametrize("size", [(64, 64), (45, 61)])  # 4:2:0 chroma needs even sizes: odd ones are padded
def test_video_wall_writes_h264_that_pyav_decodes_only_when_closed(tmp_path, size):
    path = tmp_path / "wall.mp4"
    wall = open_wall(f"video:{path}?fps=25")
    assert (wall.backend, wall.codec) == ("pyav", "libx264")
    for index in range(12):
        wall.show(_flat_frame(index, *size))
    assert not path.exists()  # still being written under a temporary name
    wall.close()
    codec, pixels, frames, fps = _decoded(path)
    assert (codec, pixels, len(frames), fps) == ("h264", "yuv420p", 12, 25.0)
    height, width = size
    assert frames[0].shape[0] - height in (0, 1) and frames[0].shape[1] - width in (0, 1)
    levels = [float(np.median(frame[:height, :width])) for frame in frames]
    assert np.allclose(levels, [10 * i + 20 for i in range(12)], atol=3)  # in order, none lost
    data = path.read_bytes()
    assert data[4:8] == b"ftyp" and data.find(b"moov") < data.find(b"mdat")  # a browser starts at once
    assert not list(tmp_path.glob(".*"))


def test_video_wall_falls_back_to_mp4v_and_says_so_once(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(video, "h264_encoder", lambda: None)
    monkeypatch.setattr(video, "opencv_writes", lambda fourcc, suffix: False)
    monkeypatch.setattr(video, "_warned_fallback", False)
    with caplog.at_level(logging.WARNING, logger="station.walls.video"):
        walls = [open_wall(f"video:{tmp_path / name}") for name in ("a.mp4", "b.mp4")]
    assert [(w.backend, w.codec) for w in walls] == [("opencv", "mp4v")] * 2
    assert len(caplog.records) == 1 and "browsers will not play" in caplog.records[0].getMessage()
    for index in range(5):
        walls[0].show(_flat_frame(index, 32, 32))
    walls[0].close()
    codec, _, frames, _ = _decoded(tmp_path / "a.mp4")
    assert codec == "mpeg4" and len(frames) == 5
    assert open_wall(f"video:{tmp_path / 'c.avi'}").codec == "MJPG"


def test_environment_faces_look_where_they_say_and_their_labels_say_it_in_words():
    env = load_environment("sky", 90)
    faces = environment_faces(env, CUBE_FACES, size=32)
    assert set(faces) == {"front", "right", "back", "left", "up", "down"}
    labels = {wall.name: wall.label for wall in CUBE_FACES}
    assert labels["front"] == "Front (−Z: where the Site A camera looks)"
    assert labels["up"] == "Up (+Y: overhead)" and labels["left"] == "Left (−X: to the camera's left)"
    assert parse_wall_directions("stage:30,10,60")[0].label == "Stage (yaw 30°, pitch 10°, 60° wide)"
    assert faces["up"].mean() > faces["front"].mean() > faces["down"].mean()  # sky above, ground below
    walls = parse_wall_directions("front:0,0,60;floor:0,-90")
    assert [w.fov_deg for w in walls] == [60.0, 90.0]
    with pytest.raises(StationError, match="name:yaw,pitch"):
        parse_wall_directions("front:0")


def test_faces_wall_rewrites_one_png_per_wall_when_the_lighting_changes(tmp_path):
    wall = open_wall(f"faces:{tmp_path}?walls=front:0,0,90;floor:0,-90,120&size=32")
    wall.show(_frame(0))
    assert not list(tmp_path.iterdir())  # no lighting yet
    wall.lighting(SimpleNamespace(env=SimpleNamespace(radiance=load_environment("sky", 90))))
    wall.show(_frame(1))
    wall.show(_frame(2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["floor.png", "front.png"] and wall.updates == 1
    front, floor = read_image(tmp_path / "front.png"), read_image(tmp_path / "floor.png")
    assert front.shape == (32, 32, 3) and front.mean() > floor.mean()
    with pytest.raises(StationError, match="size"):
        open_wall(f"faces:{tmp_path}?size=3")


def test_window_wall_draws_with_sdl_dummy_driver(monkeypatch):
    pytest.importorskip("pygame", reason="pygame (the window extra) is not installed")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    wall = open_wall("window:?fullscreen=0")
    for index in range(3):
        wall.show(_frame(index))
    assert wall.frames == 3 and wall._screen.get_size() == (64, 64)
    wall.close()


def test_sigterm_finalises_the_video_and_the_last_png_and_exits_0(tmp_path):
    video, folder = tmp_path / "wall.mp4", tmp_path / "frames"
    walls = run_on_fakes(f"video:{video}", f"files:{folder}?exr=0")
    argv = [*walls, "--summary", str(tmp_path / "summary.json")]
    process = start_station_until(argv, folder, count=5)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True
    pngs = sorted(folder.glob("frame_*.png"))
    assert len(pngs) == summary["frames"] == summary["shown"][f"files:{folder}"]
    assert read_image(pngs[-1]).shape == (96, 96, 3)
    codec, _, frames, _ = _decoded(video)
    assert codec == "h264" and len(frames) == summary["frames"]
    assert not list(Path(tmp_path).rglob(".*"))  # no temporary leftovers
