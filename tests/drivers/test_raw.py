"""RAW brackets: DNGs written here (pidng) decode linearly through rawpy and merge with a linear response."""

import numpy as np
import pytest

from station.core.calibration import InverseResponse, NoiseModel
from station.core.errors import StationError
from station.drivers.files import FilesCamera
from station.hdr.merge import merge_reference
from tests.drivers.dng import BLACK, WHITE, write_dng

pidng = pytest.importorskip("pidng.core", reason="pidng (a test dependency) writes the DNG brackets")
TIMES = (1 / 250, 1 / 60, 1 / 15)


@pytest.fixture
def raw_bracket(tmp_path):
    rng = np.random.default_rng(2)
    blocks = rng.uniform(0.02, 1.0, (16, 16))  # constant over 8×8 blocks: demosaicing is exact inside
    radiance = np.kron(blocks, np.ones((8, 8)))
    for k, t in enumerate(TIMES):
        signal = radiance * t * 15 * (WHITE - BLACK) + rng.normal(0, 2.0, radiance.shape)
        mosaic = np.clip(np.rint(BLACK + signal), 0, WHITE).astype(np.uint16)
        write_dng(tmp_path / f"frame{k}.dng", mosaic, t)
    (tmp_path / "times.txt").write_text("\n".join(f"1/{round(1 / t)}" for t in TIMES))
    return FilesCamera(str(tmp_path)).capture_bracket(), radiance


def _block_interiors(shape):
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    return ((yy % 8) >= 2) & ((yy % 8) <= 5) & ((xx % 8) >= 2) & ((xx % 8) <= 5)


def test_raw_frames_are_linear_in_exposure(raw_bracket):
    """Each frame's value per second matches the next one's within 0.5% (the ratio error)."""
    bracket, _ = raw_bracket
    assert bracket.bit_depth == 16
    inside = _block_interiors(bracket.frames[0].pixels.shape[:2])
    for a, b in zip(bracket.frames, bracket.frames[1:], strict=False):
        za, zb = a.pixels.astype(float), b.pixels.astype(float)
        usable = inside[..., None] & (za > 2000) & (zb < 60000)
        ratio = (zb / b.exposure_s)[usable] / (za / a.exposure_s)[usable]
        assert abs(np.median(ratio) - 1.0) <= 0.005


def test_raw_bracket_merges_linearly_to_the_scene(raw_bracket):
    bracket, radiance = raw_bracket
    hdr = merge_reference(bracket, InverseResponse.linear(16), NoiseModel())
    inside = _block_interiors(radiance.shape)
    measured = inside & ~(hdr.saturated | hdr.dark).any(axis=-1)
    merged = hdr.radiance[..., 1][measured]
    ratio = merged / radiance[measured]
    assert np.percentile(np.abs(ratio / np.median(ratio) - 1.0), 95) <= 0.005


def test_raw_without_times_file_is_refused(raw_bracket, tmp_path):
    (tmp_path / "times.txt").unlink()
    with pytest.raises(StationError, match="RAW files; give their times"):
        FilesCamera(str(tmp_path))


def test_a_corrupt_raw_file_is_named(tmp_path):
    (tmp_path / "bad.dng").write_bytes(b"not a raw file at all")
    (tmp_path / "times.txt").write_text("1/100\n")
    with pytest.raises(StationError, match=r"bad\.dng"):
        FilesCamera(str(tmp_path)).capture_bracket()
