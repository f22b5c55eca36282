"""``realsense://SERIAL?…`` and ``realsense:///PATH.bag?…``: Site B's RGB-D camera (an Intel
RealSense D400), or a recording of one, through librealsense's Python wrapper, pyrealsense2, pinned
at 2.56 (2.56.5), whose recorder writes the ROS 1 ``.bag`` files users have (2.58 on: ``.db3`` only).

The image work is librealsense's; this module chooses it and makes a SubjectFrame of it:

- **Streams**: depth (Z16) and colour (RGB8) at ``width`` × ``height``, ``fps`` (640×480 at 30);
  ``realsense://`` alone opens the first camera connected.
- **Filters** (off by default): ``decimation=2…8``, ``spatial=1``, ``temporal=1``, ``hole_filling=1``
  run librealsense's blocks in its post-processing guide's order, before alignment as it advises.
- **Alignment** (``rs.align``): ``align=color`` (default) resamples depth onto the colour grid,
  ``align=depth`` colour onto the depth grid (black where depth has a hole). The intrinsics are the
  aligned stream's: librealsense's ppx, ppy are OpenCV's cx, cy. 2.56's x86 align (SSE) puts a
  depth pixel's corners at round(p + ½) on the other grid where 2.58 truncates, half a pixel on:
  ``align=color`` depth lands half a colour pixel right of and below 2.58's, ``align=depth`` takes
  colour from half a colour pixel right of and below; its Brown-Conrady y also takes x's
  tangential term (both fixed in 2.58).
- **Distortion** is dropped (Intrinsics is a pinhole); a warning says once when it moves a pixel
  at the edge by over :data:`DISTORTION_TOLERANCE_PX` (:func:`distortion_px`, librealsense's own
  projection). D400 depth is rectified, so ``align=depth`` is exact; D400 colour reports (inverse)
  Brown-Conrady, zero on most D415 and D435, a few pixels at the edge on a D455.
- **Depth**: raw × the device's depth scale (``get_depth_scale()``) in metres, NaN where raw is 0.
  **Texture**: the sRGB colour, linearised. **Pairs** whose depth and colour are half a frame or
  more apart (librealsense's syncer's rule, which its pipeline's latest-of-each pairing breaks)
  are skipped.
- **Time**: ``timestamp_s`` is the depth frame's ``get_timestamp()`` in seconds, in its own domain:
  on a D400 by default ``global_time``, the camera's clock mapped onto the host's epoch clock (as
  ``time.time()``); with ``rs.option.global_time_enabled`` off, the camera's ``hardware_clock``.
  ``sequence`` is the depth frame's number.
- **Faults**: no pair within ``timeout_s`` (``wait_for_frames`` raising RuntimeError, for a
  timeout as for an unplugged camera) is a CameraDisconnected; :meth:`RealSenseSubject.reopen`
  stops and starts the stream, raising it again while the camera is still gone.
- **Recordings**: ``station record --out FILE.bag`` (:func:`record_realsense`) writes a ROS 1 bag
  with librealsense's recorder; 2.58 and later write ROS 2 ``.db3`` only, and are refused there.
  A ``.bag`` (or, from 2.58 on, a ``.db3``) plays through ``rs.config.enable_device_from_file``
  and the same processing, then ends (EndOfStream); ``pace=1`` (default) at the recorded pace,
  ``pace=0`` every frame as fast as read; ``loop=1`` plays a played-out file again (numbers and
  timestamps run on, one frame period after the last); see :class:`~.realsense_feeds.RecordingFeed`.

Frames come from a :class:`~.realsense_feeds.FrameFeed`, the seam below this processing
(:mod:`~.realsense_feeds`: a live camera or a recording through librealsense's pipeline, and the
only place pyrealsense2 is imported, lazily, so the rest of the station never needs it; without it
the URI is refused in one sentence naming the install). The tests pass a feed made of
librealsense's ``software_device`` and ``syncer`` (neither 2.56 nor 2.59 opens a software
device through a pipeline), so the filters, alignment, depth scale and intrinsics they test are
these, run by the real library.
"""

from __future__ import annotations

import inspect
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from station.core.atomic import atomic_path
from station.core.colour import srgb_to_linear
from station.core.errors import CameraDisconnected, EndOfStream, StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.core.uri import Uri, keyword_arguments, parse_uri
from station.drivers.camera import DepthSource
from station.drivers.realsense_feeds import (
    DB3_FROM,
    INSTALL,
    RECORDING_SUFFIXES,
    CameraFeed,
    FrameFeed,
    RecordingFeed,
    connected_cameras,
    librealsense,
    librealsense_version,
    version_at_least,
)

__all__ = ["RealSenseSubject", "distortion_px", "filter_chain", "list_realsense_cameras", "open_realsense"]
__all__ += ["record_realsense"]

ALIGN_TARGETS = ("color", "depth")
"""The grids ``align=`` may put depth and colour on: the colour camera's or the depth camera's."""
DISTORTION_TOLERANCE_PX = 0.5
"""How far a stream's dropped distortion may move a pixel at the edge without a warning."""
MAX_DECIMATION = 8
"""librealsense's largest decimation magnitude."""
COLOUR_CHANNELS = {"rgb8": (0, 1, 2), "bgr8": (2, 1, 0), "rgba8": (0, 1, 2), "bgra8": (2, 1, 0)}
"""Where R, G and B sit in each 8-bit colour format a recording may hold."""
SRGB8_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)
"""The linear value of each sRGB code, looked up rather than computed per pixel."""


def filter_chain(*, decimation: int, spatial: bool, temporal: bool, hole_filling: bool) -> list[Any]:
    """librealsense's post-processing blocks for these options, in its guide's order (the disparity
    pair only around spatial and temporal, which smooth best in disparity); each processes a whole
    frameset, changing only its depth."""
    rs = librealsense()
    chain: list[Any] = [rs.decimation_filter(float(decimation))] if decimation > 1 else []
    smoothing = [make() for on, make in ((spatial, rs.spatial_filter), (temporal, rs.temporal_filter)) if on]
    if smoothing:
        chain += [rs.disparity_transform(True), *smoothing, rs.disparity_transform(False)]
    return [*chain, rs.hole_filling_filter()] if hole_filling else chain


def distortion_px(lens: Any) -> float:
    """How far librealsense's projection with ``lens``'s distortion puts the pinhole ray through a
    corner, an edge's middle or the centre of the image, in pixels, at worst: what a pinhole costs."""
    rs = librealsense()
    worst = 0.0
    for x in (0.0, 0.5, 1.0):
        for y in (0.0, 0.5, 1.0):
            u, v = x * (lens.width - 1), y * (lens.height - 1)
            ray = [(u - lens.ppx) / lens.fx, (v - lens.ppy) / lens.fy, 1.0]
            projected_u, projected_v = rs.rs2_project_point_to_pixel(lens, ray)
            worst = max(worst, float(np.hypot(projected_u - u, projected_v - v)))
    return worst


def _together(depth: Any, colour: Any) -> bool:
    """Whether a depth and a colour frame are both there and of one moment: less than half a
    frame apart, librealsense's syncer's rule (frames of different clocks cannot be compared)."""
    if not (depth and colour):
        return False
    if depth.get_frame_timestamp_domain() != colour.get_frame_timestamp_domain():
        return True
    return abs(depth.get_timestamp() - colour.get_timestamp()) < 500.0 / depth.profile.fps()


def colour_texture(colour: Any) -> np.ndarray:
    """Linear RGB float32 (H, W, 3) of an 8-bit sRGB colour frame in one of :data:`COLOUR_CHANNELS`."""
    kind = str(colour.profile.format()).rpartition(".")[2]
    if kind not in COLOUR_CHANNELS:
        raise StationError(f"colour frames in {kind} are not one of {', '.join(COLOUR_CHANNELS)}")
    return SRGB8_TO_LINEAR[np.asanyarray(colour.get_data())[..., list(COLOUR_CHANNELS[kind])]]


class RealSenseSubject(DepthSource):
    """Depth and texture from a :class:`FrameFeed`, filtered and aligned by librealsense (module
    docstring); a context manager; :meth:`reopen` after a CameraDisconnected."""

    def __init__(
        self,
        feed: FrameFeed,
        *,
        align: str = "color",
        decimation: int = 1,
        spatial: bool = False,
        temporal: bool = False,
        hole_filling: bool = False,
        timeout_s: float = 2.0,
    ) -> None:
        if align not in ALIGN_TARGETS:
            raise StationError(
                f"align={align!r} is not color (depth onto colour's grid) or depth (the other way)"
            )
        if not 1 <= decimation <= MAX_DECIMATION:
            raise StationError(f"decimation={decimation} must be from 1 (off) to {MAX_DECIMATION}")
        if not timeout_s > 0:
            raise StationError(f"timeout_s={timeout_s} must be positive")
        self.feed, self.align, self.timeout_s, self.paced = feed, align, timeout_s, feed.paced
        self._filter_chain = partial(
            filter_chain, decimation=decimation, spatial=spatial, temporal=temporal, hole_filling=hole_filling
        )
        self.warnings: list[str] = []
        self._clock = _RunningClock()
        self._start()

    def _start(self) -> None:
        """Start the feed and take what its device and the options fix: the depth scale, the
        alignment, and fresh filters (the temporal filter's history restarts with the stream)."""
        rs = librealsense()
        device = self.feed.start()
        self.source_id = self.feed.name
        try:
            self.depth_scale_m = float(device.first_depth_sensor().get_depth_scale())
        except RuntimeError:
            self.feed.stop()
            raise StationError(f"{self.source_id} has no depth sensor") from None
        self._align = rs.align(getattr(rs.stream, self.align))
        self._chain = self._filter_chain()
        self._intrinsics: Intrinsics | None = None

    def close(self) -> None:
        self.feed.stop()

    def reopen(self) -> None:
        """Stop and start the stream again; a CameraDisconnected while the camera is still gone."""
        self.close()
        try:
            self._start()
        except (StationError, RuntimeError) as error:  # librealsense's own, while it re-enumerates
            raise CameraDisconnected(str(error)) from None

    def read(self) -> SubjectFrame:
        frameset = self._next_frameset()
        for block in self._chain:
            frameset = block.process(frameset).as_frameset()
        aligned = self._align.process(frameset)
        return self._subject_frame(aligned.get_depth_frame(), aligned.get_color_frame())

    def _next_frameset(self) -> Any:
        """The next frameset of depth and colour of one moment (:func:`_together`; a syncer's
        first ones hold one stream), within ``timeout_s``."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                frameset = self.feed.wait_for_frames(max(1, round((deadline - time.monotonic()) * 1000)))
            except RuntimeError as error:
                if self.feed.ended():
                    raise EndOfStream(f"{self.source_id} has played out") from None
                if self.feed.live:
                    raise self._silent(f"librealsense: {error}") from None
                deadline = time.monotonic() + self.timeout_s  # a recording paused: wait on
                continue
            if _together(frameset.get_depth_frame(), frameset.get_color_frame()):
                return frameset
            if time.monotonic() > deadline and self.feed.live:
                raise self._silent("none of its depth and colour frames were of one moment")

    def _silent(self, detail: str) -> CameraDisconnected:
        return CameraDisconnected(
            f"{self.source_id} delivered no depth and colour frames for {self.timeout_s:g} s ({detail})"
        )

    def _subject_frame(self, depth: Any, colour: Any) -> SubjectFrame:
        raw = np.asanyarray(depth.get_data())
        if self._intrinsics is None:
            self._intrinsics = self._pinhole(depth.profile.as_video_stream_profile().get_intrinsics())
        return SubjectFrame(
            depth_m=np.where(raw > 0, raw * self.depth_scale_m, np.nan).astype(np.float32),
            texture_rgb=colour_texture(colour),
            intrinsics=self._intrinsics,
            **self._clock.stamp(int(depth.get_frame_number()), depth.get_timestamp() / 1000.0, depth),
            source_id=self.source_id,
        )

    def _pinhole(self, lens: Any) -> Intrinsics:
        """The aligned stream's pinhole, with a warning once when its dropped distortion matters."""
        moved = distortion_px(lens)
        if moved > DISTORTION_TOLERANCE_PX:
            model = str(lens.model).rpartition(".")[2]
            message = (
                f"{self.source_id}: the {self.align} stream's {model} distortion moves pixels by up to "
                f"{moved:.1f} px at the edge; the station takes it as a pinhole"
            )
            self.warnings.append(message)
            print(f"warning: {message}", file=sys.stderr)
        return Intrinsics(lens.fx, lens.fy, lens.ppx, lens.ppy, lens.width, lens.height)


def list_realsense_cameras() -> list[tuple[str, str]]:
    """(uri, description) of each connected camera, for ``station devices``; a StationError when
    pyrealsense2 is missing."""
    return [(f"realsense://{serial}", described) for serial, described in connected_cameras()]


def _keywords(factory: Callable, hidden: tuple[str, ...] = ()) -> set[str]:
    """The keyword-only parameters of ``factory``: the URI options it takes."""
    parameters = inspect.signature(factory).parameters.items()
    return {name for name, p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in hidden}


def open_realsense(uri: Uri, *, record_to: Path | None = None) -> RealSenseSubject:
    """The subject ``uri`` names (``station.drivers.sources`` opens ``realsense://`` here): a
    recording when its target ends in one of :data:`RECORDING_SUFFIXES`, else the camera of that
    serial. Each option goes to the feed or to the processing, by name; ``record_to`` records a
    camera as it streams."""
    librealsense()
    recording = Path(uri.target).suffix in RECORDING_SUFFIXES
    if recording and record_to is not None:
        raise StationError(f"{uri.label} is a recording already; copy the file rather than record it")
    feed_type: Callable[..., FrameFeed] = RecordingFeed if recording else CameraFeed
    feed_keys = _keywords(feed_type, hidden=("record_to",))
    known = feed_keys | _keywords(RealSenseSubject)
    unknown = sorted(uri.params.keys() - known)
    if unknown:
        raise StationError(f"{uri.label} has no option {unknown[0]!r}; it takes {', '.join(sorted(known))}")
    feed_uri = replace(uri, params={k: v for k, v in uri.params.items() if k in feed_keys})
    subject_uri = replace(uri, params={k: v for k, v in uri.params.items() if k not in feed_keys})
    feed_options = keyword_arguments(feed_uri, feed_type, hidden=("record_to",))
    if record_to is not None:
        feed_options["record_to"] = record_to
    return RealSenseSubject(
        feed_type(uri.target, **feed_options), **keyword_arguments(subject_uri, RealSenseSubject)
    )


def record_realsense(text: str, frames: int, out: str | Path, *, overwrite: bool = False) -> Path:
    """Record ``frames`` framesets of the camera ``text`` names into the ROS 1 bag ``out`` with
    librealsense's recorder: the raw streams, which ``realsense:///OUT`` plays through the filters
    and alignment again. Written under a temporary name, then renamed. Refused where librealsense
    is :data:`~.realsense_feeds.DB3_FROM` or later, whose recorder writes ``.db3`` only."""
    out, uri = Path(out), parse_uri(text)
    if uri.scheme != "realsense":
        raise StationError(f"{text!r} is not a realsense:// camera; only those record to .bag files")
    if out.suffix != ".bag":
        raise StationError(f"RealSense recordings are .bag files; name the recording {out.stem}.bag")
    version = librealsense_version()
    if version_at_least(version, DB3_FROM):
        raise StationError(
            f"librealsense {version} records .db3 files only, and the station records .bag with 2.56: "
            f"{INSTALL} (pyrealsense2<2.57)"
        )
    if frames < 1:
        raise StationError(f"--frames {frames} must be at least 1")
    if out.exists() and not overwrite:
        raise StationError(f"{out} already exists; choose a new name or pass --overwrite")
    with atomic_path(out) as tmp, open_realsense(uri, record_to=tmp) as camera:
        for _ in range(frames):
            camera.read()
    return out


class _RunningClock:
    """Sequence numbers and timestamps that run on when the stream starts again (a looped
    recording played from its start, a camera reopened with its counter reset): a frame numbered
    at or below the last one continues one frame period after it."""

    def __init__(self) -> None:
        self._last: tuple[int, float] | None = None
        self._offset = (0, 0.0)

    def stamp(self, number: int, timestamp_s: float, frame: Any) -> dict[str, Any]:
        if self._last is not None and number + self._offset[0] <= self._last[0]:
            period_s = 1.0 / max(frame.profile.fps(), 1)
            self._offset = (self._last[0] + 1 - number, self._last[1] + period_s - timestamp_s)
        sequence, stamp_s = number + self._offset[0], timestamp_s + self._offset[1]
        self._last = (sequence, stamp_s)
        return {"sequence": sequence, "timestamp_s": stamp_s}
