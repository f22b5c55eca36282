"""Image files through OpenImageIO: EXR for float, PNG/TIFF for integer codes.

Writes go to a temporary name in the same folder and are renamed into place, so a
reader never sees a half-written file. Read failures name the file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from station.core.errors import StationError

__all__ = ["atomic_path", "read_image", "write_image"]

_OIIO_TYPES = {
    np.dtype(np.uint8): oiio.UINT8,
    np.dtype(np.uint16): oiio.UINT16,
    np.dtype(np.float16): oiio.HALF,
    np.dtype(np.float32): oiio.FLOAT,
}


class atomic_path:  # noqa: N801 - used like a function: `with atomic_path(p) as tmp:`
    """Context manager yielding a temporary sibling path that is renamed to ``path`` on success."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{self.path.stem}.", suffix=self.path.suffix, dir=self.path.parent
        )
        os.close(fd)
        self.tmp = Path(name)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def write_image(
    path: str | os.PathLike, pixels: np.ndarray, channel_names: Sequence[str] | None = None
) -> None:
    """Write an (H, W) or (H, W, C) array; the file type follows the suffix; EXR may name its channels."""
    array = np.ascontiguousarray(pixels)
    if array.dtype not in _OIIO_TYPES:
        raise StationError(f"cannot write {array.dtype} pixels to {path}")
    if array.ndim == 2:  # OpenImageIO misreads 2-D arrays; always hand it (H, W, C)
        array = array[..., None]
    height, width, channels = array.shape
    spec = oiio.ImageSpec(width, height, channels, _OIIO_TYPES[array.dtype])
    if channel_names is not None:
        if len(channel_names) != channels:
            raise StationError(f"{len(channel_names)} channel names for {channels} channels in {path}")
        spec.channelnames = tuple(channel_names)
    if Path(path).suffix.lower() == ".exr":
        spec.attribute("compression", "zip")
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise StationError(f"cannot write image {path}: {_first_line(oiio.geterror())}")
        ok = out.write_image(array)
        out.close()
        if not ok:
            raise StationError(f"cannot write image {path}: {_first_line(out.geterror())}")


def read_image(path: str | os.PathLike, dtype: type | None = None) -> np.ndarray:
    """Read an image as (H, W, C), in its stored type unless ``dtype`` is given."""
    path = Path(path)
    if not path.is_file():
        raise StationError(f"image file {path} does not exist")
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise StationError(f"cannot read image {path}: {_first_line(oiio.geterror()) or 'unknown format'}")
    try:
        spec = image.spec()
        fmt = oiio.TypeDesc(spec.format) if dtype is None else _OIIO_TYPES[np.dtype(dtype)]
        pixels = image.read_image(fmt)
        if pixels is None or image.has_error:
            reason = _first_line(image.geterror()) or "truncated data"
            raise StationError(f"cannot read image {path}: {reason}")
    finally:
        image.close()
    return np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)


def _first_line(message: str) -> str:
    return message.strip().splitlines()[0] if message.strip() else ""
