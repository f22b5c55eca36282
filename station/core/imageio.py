"""Image files through OpenImageIO: EXR for float, PNG/TIFF for integer codes.

Writes go to a temporary name in the same folder and are renamed into place only once the
encoder reported no error, so a reader never sees a half-written file and a full disk leaves
none (OpenImageIO's ``write_image`` returns True on a short write; only its error queue says
so): a failed write raises :class:`WriteError`. Reads check the header against
:data:`MAX_PIXELS` and :data:`MAX_CHANNELS` before decoding, so a small file that declares a
huge image is refused before it takes the memory. Read failures name the file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from station.core.atomic import WriteError, atomic_path
from station.core.errors import StationError

__all__ = [
    "MAX_CHANNELS",
    "MAX_PIXELS",
    "max_pixels",
    "read_image",
    "read_radiance",
    "write_image",
]

MAX_PIXELS = 16384 * 8192
"""The most pixels (width × height) an image read may have, 134 MP: a 16K lat-long HDRI fits, a
20000 × 20000 PNG (1.3 MB on disk, 10.7 GB of memory in ``station ball``) does not.
``$STATION_MAX_PIXELS`` overrides it (:func:`max_pixels`)."""
MAX_CHANNELS = 64
"""The most channels an image read may have (a merged EXR has 9)."""
RINGING = 0.05
"""Negative texels a radiance file may hold, as a fraction of its mean magnitude: real HDRIs
carry filter ringing (every CC0 probe in ../shared/data has some, at most 2.5% of its mean, in
under 0.6% of texels), which :func:`read_radiance` sets to zero; deeper ones are refused."""
MAX_PIXELS_VARIABLE = "STATION_MAX_PIXELS"
"""The environment variable that overrides :data:`MAX_PIXELS` for every command that reads images."""


_OIIO_TYPES = {
    np.dtype(np.uint8): oiio.UINT8,
    np.dtype(np.uint16): oiio.UINT16,
    np.dtype(np.float16): oiio.HALF,
    np.dtype(np.float32): oiio.FLOAT,
}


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
        if out is None:
            reason = _first_line(oiio.geterror()) or "unknown format"
            raise StationError(f"cannot write image {path}: {reason}")
        if not out.open(str(tmp), spec):
            raise WriteError.of("image", path, _first_line(out.geterror()) or "it will not open", tmp)
        written = out.write_image(array)
        closed = out.close()
        reason = _first_line(out.geterror())
        if not (written and closed) or reason:
            raise WriteError.of("image", path, reason, tmp)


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
        _check_size(path, spec)
        fmt = oiio.TypeDesc(spec.format) if dtype is None else _OIIO_TYPES[np.dtype(dtype)]
        pixels = image.read_image(fmt)
        if pixels is None or image.has_error:
            reason = _first_line(image.geterror()) or "truncated data"
            raise StationError(f"cannot read image {path}: {reason}")
    finally:
        image.close()
    return np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)


def read_radiance(path: str | os.PathLike, what: str) -> np.ndarray:
    """Linear RGB radiance from an EXR or HDR file, as float32 (H, W, 3): NaN and inf refused,
    negative ringing down to :data:`RINGING` of the mean set to zero, anything deeper refused
    (``what`` names the file's role in the sentence)."""
    radiance = read_image(path, np.float32)[..., :3]
    if not np.all(np.isfinite(radiance)):
        raise StationError(f"{what} {path} holds NaN or inf texels; radiance is neither")
    deepest = float(radiance.min(initial=0.0))
    if deepest < 0:
        scale = float(np.abs(radiance, dtype=np.float64).mean())
        if -deepest > RINGING * scale:
            raise StationError(
                f"{what} {path} holds negative radiance down to {deepest:.4g}, more than filter "
                f"ringing ({RINGING:.0%} of its mean {scale:.4g}); radiance cannot be negative"
            )
        radiance = np.maximum(radiance, 0.0)
    return np.ascontiguousarray(radiance)


def max_pixels() -> int:
    """:data:`MAX_PIXELS`, or ``$STATION_MAX_PIXELS`` where it is set (a whole number, ``1e9`` allowed)."""
    text = os.environ.get(MAX_PIXELS_VARIABLE, "").strip()
    if not text:
        return MAX_PIXELS
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 1 and value == int(value)):
        raise StationError(f"{MAX_PIXELS_VARIABLE}={text!r} must be a whole number of pixels, such as 4e8")
    return int(value)


def _check_size(path: Path, spec: oiio.ImageSpec) -> None:
    """Refuse, from the header alone, an image larger than the stated limits."""
    pixels, limit = spec.width * spec.height * max(spec.depth, 1), max_pixels()
    if pixels > limit:
        raise StationError(
            f"image {path} is {spec.width} x {spec.height} ({pixels / 1e6:.0f} MP), over the limit of "
            f"{limit / 1e6:.0f} MP; set {MAX_PIXELS_VARIABLE}={pixels} to read it anyway"
        )
    if spec.nchannels > MAX_CHANNELS:
        raise StationError(f"image {path} has {spec.nchannels} channels, more than {MAX_CHANNELS}")


def _first_line(message: str) -> str:
    return message.strip().splitlines()[0] if message.strip() else ""
