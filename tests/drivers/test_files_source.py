"""files://DIR: bracket folders with a times file or EXIF exposure times."""

import numpy as np
import pytest

from station.core.errors import EndOfStream, StationError
from station.core.imageio import write_image
from station.drivers.files import FilesCamera, read_times_file
from station.drivers.sources import open_camera


def _folder(tmp_path, times_text=None, count=3, dtype=np.uint8):
    rng = np.random.default_rng(0)
    for k in range(count):
        write_image(tmp_path / f"img{k}.png", rng.integers(0, 200, (6, 8, 3)).astype(dtype))
    if times_text is not None:
        (tmp_path / "times.txt").write_text(times_text)
    return tmp_path


def test_times_file_with_fractions_gives_a_sorted_bracket(tmp_path):
    folder = _folder(tmp_path, "1/30\n# comment\n0.004\n1/1024\n")
    camera = open_camera(f"files://{folder}")
    bracket = camera.capture_bracket()
    assert bracket.exposures_s == pytest.approx((1 / 1024, 0.004, 1 / 30))
    assert bracket.bit_depth == 8
    with pytest.raises(EndOfStream):
        camera.capture_bracket()


def test_sixteen_bit_images_keep_their_depth(tmp_path):
    folder = _folder(tmp_path, "1\n2\n", count=2, dtype=np.uint16)
    assert FilesCamera(str(folder)).capture_bracket().bit_depth == 16


@pytest.mark.parametrize(
    "text, message",
    [
        ("1/30\n1/60\n", "gives 2 exposure times for 3 images"),
        ("1/30\n0\n1\n", "line 2"),
        ("a\n1\n2\n", "line 1"),
    ],
)
def test_bad_times_files_are_refused(tmp_path, text, message):
    folder = _folder(tmp_path, text)
    with pytest.raises(StationError, match=message):
        FilesCamera(str(folder))


def test_no_times_and_no_exif_is_refused(tmp_path):
    with pytest.raises(StationError, match="no EXIF ExposureTime"):
        FilesCamera(str(_folder(tmp_path)))


def test_empty_folder_is_refused(tmp_path):
    with pytest.raises(StationError, match="no PNG, TIFF, JPEG or RAW"):
        FilesCamera(str(tmp_path))


def test_times_file_parser_reads_the_memorial_format(tmp_path):
    path = tmp_path / "shutter_times.txt"
    path.write_text("32\n16\n1/1024\n")
    assert read_times_file(path) == [32.0, 16.0, 1 / 1024]


def test_memorial_sequence_opens(shared_data):
    bracket = open_camera(f"files://{shared_data / 'memorial'}").capture_bracket()
    assert len(bracket.frames) == 16
    assert bracket.exposures_s[0] == pytest.approx(1 / 1024) and bracket.exposures_s[-1] == 32.0
    assert bracket.frames[0].pixels.shape == (768, 512, 3)
    # brighter with longer exposure
    means = [f.pixels.mean() for f in bracket.frames]
    assert means[0] < means[8] < means[-1]
