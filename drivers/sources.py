"""Open any camera or subject source by its URI.

=========================  ==========================================================
``fake://mirrorball?…``    :class:`~.fake_camera.FakeMirrorBallCamera` (keys: its keyword arguments)
``fake://subject?…``       :class:`~.fake_subject.FakeSubject`
``replay://DIR?…``         :class:`~.replay.ReplayCamera` / :class:`~.replay.ReplaySubject`
``files://DIR``            :class:`~.files.FilesCamera`, or as a subject :class:`~.depth_folder.DepthFolder`
``v4l2:///dev/videoN?…``   :class:`~.v4l2.V4L2Camera` (width, height, fps, format, latency)
``usb://VID:PID?…``        :class:`~.ptp.PtpCamera`, or a UVC webcam (:mod:`~.uvc`; ``index``)
``realsense://SERIAL?…``   :class:`~.realsense.RealSenseSubject` (subjects only; or a recording, ``realsense:///FILE.bag``)
=========================  ==========================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TypeVar

from station.core.errors import StationError
from station.core.uri import Uri, keyword_arguments, parse_uri
from station.drivers.camera import Camera, DepthSource
from station.drivers.depth_folder import DepthFolder, is_depth_folder
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.drivers.files import FilesCamera
from station.drivers.fixture import MAX_BRACKETS, Fixture
from station.drivers.realsense import open_realsense
from station.drivers.replay import ReplayCamera, ReplaySubject
from station.drivers.v4l2 import V4L2Camera, open_capture

__all__ = ["CAMERA_SCHEMES", "SUBJECT_SCHEMES", "open_camera", "open_source", "open_subject"]

_HIDDEN = ("response", "source_id")
S = TypeVar("S")


def _fake(expected: str, factory: Callable[..., S]) -> Callable[[Uri], S]:
    def open_fake(uri: Uri) -> S:
        if uri.target != expected:
            raise StationError(f"{uri.text!r}: the fake here is fake://{expected}, not fake://{uri.target}")
        return factory(**keyword_arguments(uri, factory, hidden=_HIDDEN))

    return open_fake


def _with_folder(factory: Callable[..., S]) -> Callable[[Uri], S]:
    def open_folder(uri: Uri) -> S:
        if not uri.target:
            raise StationError(f"{uri.text!r} names no folder")
        return factory(uri.target, **keyword_arguments(uri, factory))

    return open_folder


def _v4l2(uri: Uri) -> V4L2Camera:
    if not uri.target.startswith("/dev/"):
        raise StationError(f"{uri.text!r} names no device; use v4l2:///dev/videoN")
    hidden = ("capture_factory", "controls_factory")
    return V4L2Camera(uri.target, **keyword_arguments(uri, V4L2Camera, hidden=hidden))


def _usb(uri: Uri) -> Camera:
    """A PTP still camera, or a UVC webcam no kernel driver owns (exposure over USB, frames
    through OpenCV's capture number ``index``)."""
    from station.drivers.ptp import PtpCamera
    from station.drivers.usb_devices import STILL_IMAGE, VIDEO, camera_class, find_usb_device, parse_vid_pid
    from station.drivers.uvc import UvcCapture, UvcExposureControl

    vid, pid = parse_vid_pid(uri.target)
    device = find_usb_device(vid, pid)
    kind = camera_class(device)
    if kind == STILL_IMAGE:
        return PtpCamera(vid, pid, **keyword_arguments(uri, PtpCamera, hidden=("backend",)))
    if kind == VIDEO:
        options = dict(uri.params)
        index = int(options.pop("index", "0"))
        control = UvcExposureControl(device)
        rest = replace(uri, params=options)
        return V4L2Camera(
            f"usb:{uri.target}",
            capture_factory=lambda _: UvcCapture(open_capture(index), control),
            **keyword_arguments(rest, V4L2Camera, hidden=("capture_factory", "controls_factory")),
        )
    raise StationError(f"USB device {uri.target} is neither a UVC webcam nor a PTP still camera")


CAMERA_SCHEMES: dict[str, Callable[[Uri], Camera]] = {
    "fake": _fake("mirrorball", FakeMirrorBallCamera),
    "replay": _with_folder(ReplayCamera),
    "files": _with_folder(FilesCamera),
    "v4l2": _v4l2,
    "usb": _usb,
}
SUBJECT_SCHEMES: dict[str, Callable[[Uri], DepthSource]] = {
    "fake": _fake("subject", FakeSubject),
    "replay": _with_folder(ReplaySubject),
    "files": _with_folder(DepthFolder),
    "realsense": open_realsense,
}


def open_source(text: str) -> Camera | DepthSource:
    """A camera or a subject source, whichever ``text`` names (a replay goes by its stream's kind)."""
    uri = parse_uri(text)
    if uri.scheme == "fake":
        return open_subject(text) if uri.target == "subject" else open_camera(text)
    if uri.scheme == "realsense" or (uri.scheme == "files" and is_depth_folder(uri.target)):
        return open_subject(text)
    if uri.scheme == "replay" and uri.target:
        limit = keyword_arguments(uri, ReplayCamera).get("max_brackets", MAX_BRACKETS)
        fixture = Fixture(uri.target, max_brackets=limit)
        stream = uri.params.get("stream")
        kinds = (
            {fixture.streams[stream]["kind"]}
            if stream in fixture.streams
            else {s["kind"] for s in fixture.streams.values()} - {"lighting"}  # Site B's --lighting
        )
        if kinds == {"subject"}:
            return open_subject(text)
        if len(kinds) > 1:
            raise StationError(f"{text!r} holds camera and subject streams; pick one with ?stream=NAME")
    return open_camera(text)


def open_camera(text: str) -> Camera:
    """A camera for ``text``, or a one-sentence error naming what is wrong with it."""
    return _open(text, CAMERA_SCHEMES, "camera")


def open_subject(text: str) -> DepthSource:
    """A subject source for ``text``, or a one-sentence error naming what is wrong with it."""
    return _open(text, SUBJECT_SCHEMES, "subject")


def _open(text: str, schemes: dict[str, Callable], kind: str):
    uri = parse_uri(text)
    if uri.scheme not in schemes:
        known = ", ".join(f"{s}://" for s in schemes)
        raise StationError(f"{text!r} is not a {kind} source; {kind} URIs start with {known}")
    return schemes[uri.scheme](uri)
