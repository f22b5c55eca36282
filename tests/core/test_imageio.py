"""Image files: a write that fails (a short write OpenImageIO reports only in its error queue,
ENOSPC on the temporary file; a real full disk: tests/walls/test_full_disk.py) raises
WriteError and leaves nothing under the file's name; a read refuses, from the header alone,
an image over the stated size limits."""

from __future__ import annotations

import errno
import struct
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import OpenImageIO as oiio
import pytest

from station.core import imageio
from station.core.atomic import WriteError, atomic_path
from station.core.errors import StationError
from station.core.imageio import MAX_CHANNELS, read_image, write_image
from tests.conftest import run_station

SHORT_WRITE = "Write error at position 161, could only write 3935/8192 bytes"


class _ShortWriter:
    """OpenImageIO's ImageOutput as a full disk leaves it: ``write_image`` returns True, a
    quarter of the file reaches the disk, and only ``geterror`` says so."""

    def __init__(self, real: oiio.ImageOutput) -> None:
        self.real, self.name = real, ""

    def open(self, name: str, spec: oiio.ImageSpec) -> bool:
        self.name = name
        return self.real.open(name, spec)

    def write_image(self, pixels: np.ndarray) -> bool:
        return self.real.write_image(pixels)

    def close(self) -> bool:
        closed = self.real.close()
        data = Path(self.name).read_bytes()
        Path(self.name).write_bytes(data[: len(data) // 4])
        return closed

    def geterror(self) -> str:
        return SHORT_WRITE


def _short_writes(monkeypatch) -> None:
    create = oiio.ImageOutput.create
    fake = SimpleNamespace(create=lambda name: _ShortWriter(create(name)))
    monkeypatch.setattr(imageio.oiio, "ImageOutput", fake)


@pytest.mark.parametrize("suffix, dtype", [(".png", np.uint8), (".exr", np.float32)])
def test_a_short_write_raises_and_leaves_nothing(tmp_path, monkeypatch, suffix, dtype):
    _short_writes(monkeypatch)
    with pytest.raises(WriteError, match=f"cannot write image .*frame{suffix}: .*could only write"):
        write_image(tmp_path / f"frame{suffix}", np.ones((32, 32, 3), dtype))
    assert list(tmp_path.iterdir()) == []


def test_enospc_on_the_temporary_file_names_the_file(tmp_path):
    target = tmp_path / "summary.json"
    with pytest.raises(WriteError) as raised, atomic_path(target) as tmp:
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    assert str(target) in str(raised.value) and ".summary." not in str(raised.value)
    assert list(tmp_path.iterdir()) == []


def _grey_png(path: Path, size: int, *, whole: bool) -> None:
    """A ``size`` × ``size`` PNG of one grey, written row by row (0.4 MB for 20000², which
    decodes to 400 MB); without ``whole`` it holds only its first row, so that only a check of
    the header, before any decoding, can say anything about it."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    compressor = zlib.compressobj(9)
    row = b"\0" + b"\x80" * size
    rows = b"".join(compressor.compress(row) for _ in range(size if whole else 1)) + compressor.flush()
    header = struct.pack(">IIBBBBB", size, size, 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", rows) + chunk(b"IEND", b"")
    )


def test_a_huge_image_is_refused_from_its_header(tmp_path):
    path = tmp_path / "huge.png"
    _grey_png(path, 20000, whole=False)
    with pytest.raises(StationError, match=r"20000 x 20000 \(400 MP\), over the limit of 134 MP"):
        read_image(path)


@pytest.mark.parametrize(
    "limit, refused", [("100", "over the limit"), ("1e9", None), ("-5", "STATION_MAX_PIXELS='-5' must be")]
)
def test_the_pixel_limit_is_overridden_by_the_environment(tmp_path, monkeypatch, limit, refused):
    path = tmp_path / "small.png"
    write_image(path, np.zeros((16, 16, 3), np.uint8))
    monkeypatch.setenv("STATION_MAX_PIXELS", limit)
    if refused is None:
        assert read_image(path).shape == (16, 16, 3)
    else:
        with pytest.raises(StationError, match=refused):
            read_image(path)


def test_too_many_channels_are_refused(tmp_path):
    path = tmp_path / "many.exr"
    write_image(path, np.zeros((2, 2, MAX_CHANNELS + 1), np.float32))
    with pytest.raises(StationError, match=f"{MAX_CHANNELS + 1} channels, more than {MAX_CHANNELS}"):
        read_image(path)


def test_station_ball_refuses_a_small_file_of_a_huge_image(tmp_path):
    """The issue's case: a 20000 × 20000 PNG of one colour (0.4 MB here) took 10.7 GB."""
    path = tmp_path / "huge.png"
    _grey_png(path, 20000, whole=True)
    done = run_station(["ball", "--image", str(path)])
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"station: error: image {path} is 20000 x 20000 (400 MP), over the limit of 134 MP; "
        "set STATION_MAX_PIXELS=400000000 to read it anyway"
    ]
