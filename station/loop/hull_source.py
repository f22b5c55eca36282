"""``hull://RIG.json`` as a subject: the rig's cameras, read together, through the visual hull
(:class:`~station.subject.hull.stage.HullStage`) into a :class:`SubjectFrame` per capture.

``hull://RIG.json`` reads the cameras the rig file names (folders of captures or camera URIs,
:class:`~station.drivers.rig_frames.RigFrames`; ``pace=`` and ``loop=`` as for a depth folder).
``hull://fake?views=8`` runs the simulated rig (:class:`~station.drivers.fake_rig.FakeRig`, all
its keyword options: ``noise``, ``camouflage``, ``calibration_error_deg``, …). Both take the hull's
own options: ``method`` (the silhouettes: plate or mog2), ``backend`` (the depth and texture
kernels: opencl, or numpy for the float64 depth reference) and ``blend`` (how many views the
texture blends).

A capture in which a view shows no one (so there is no hull) is refused in one sentence when it
is the first (a plate of another scene, a camera looking away), unless the silhouettes learn the
empty scene from the first captures (MOG2 with no plates); later, the user stepping out of the
rig gives an empty frame, said once in the log, and the loop goes on.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Protocol

from station.core.errors import StationError
from station.core.frames import SubjectFrame
from station.core.rig import Rig, RigCapture, load_rig
from station.core.uri import Uri, keyword_arguments
from station.drivers.camera import DepthSource
from station.drivers.fake_rig import FakeRig
from station.drivers.rig_frames import RigFrames, read_plate
from station.subject.hull.depth import HullDepthSettings
from station.subject.hull.silhouettes import SilhouetteSettings
from station.subject.hull.stage import EmptyCaptureError, HullSettings, HullStage
from station.subject.hull.texture import TextureSettings

__all__ = ["HullSubject", "open_hull"]

log = logging.getLogger(__name__)

HULL_OPTIONS = ("method", "backend", "blend")
"""The hull's own URI options (:func:`_hull_options`); the rest go to the rig's source."""


class Captures(Protocol):
    def read(self) -> RigCapture: ...


class HullSubject(DepthSource):
    """The visual hull of each capture of a rig."""

    def __init__(
        self,
        captures: Captures,
        stage: HullStage,
        source_id: str,
        *,
        paced: bool = False,
        learns: bool = False,
    ) -> None:
        """``learns``: the silhouettes learn the empty scene from the first captures (MOG2 with no
        plates), so a first capture that shows no one is expected rather than refused."""
        self.captures = captures
        self.stage = stage
        self.source_id = source_id
        self.paced = paced
        self.learns = learns
        self._read = 0
        self._empty = False

    def close(self) -> None:
        close = getattr(self.captures, "close", None)
        if close is not None:
            close()

    def read(self) -> SubjectFrame:
        capture = self.captures.read()
        self._read += 1
        try:
            frame = self.stage(capture, self.source_id)
        except EmptyCaptureError as error:
            if self._read == 1 and not self.learns:
                raise
            if not self._empty:
                log.warning("%s; relighting an empty frame until someone is back", error)
            self._empty = True
            return self.stage.empty_frame(capture, self.source_id)
        self._empty = False
        return frame


def open_hull(uri: Uri) -> HullSubject:
    """The hull subject that ``uri`` names (see the module docstring)."""
    own: dict[str, str] = {
        key: uri.params[key] for key in ("method", "backend", "blend") if key in uri.params
    }
    rest = replace(uri, params={k: v for k, v in uri.params.items() if k not in own})
    settings = _settings(replace(uri, params=own))
    if uri.target == "fake":
        fake = FakeRig(**keyword_arguments(rest, FakeRig, also=HULL_OPTIONS))
        return HullSubject(fake, HullStage(fake.rig, fake.backgrounds, settings), "hull:fake")
    if not uri.target:
        raise StationError(f"{uri.text!r} names no rig file; use hull://RIG.json or hull://fake")
    rig = load_rig(uri.target)
    frames = RigFrames(rig, **keyword_arguments(rest, RigFrames, also=HULL_OPTIONS))
    try:
        plates = _plates(rig, settings)
        stage = HullStage(rig, plates, settings)
    except BaseException:
        frames.close()
        raise
    name = f"hull:{rig.path.name if rig.path else 'rig'}"
    return HullSubject(frames, stage, name, paced=frames.paced, learns=plates is None)


def _settings(uri: Uri) -> HullSettings:
    """The hull's settings with the URI's ``method``, ``backend`` and ``blend``."""
    options = keyword_arguments(uri, _hull_options)
    defaults = HullSettings()
    return HullSettings(
        silhouettes=SilhouetteSettings(method=options.get("method", defaults.silhouettes.method)),
        depth=HullDepthSettings(backend=options.get("backend", defaults.depth.backend)),
        texture=TextureSettings(
            views=options.get("blend", defaults.texture.views),
            backend=options.get("backend", defaults.texture.backend),
        ),
    )


def _hull_options(*, method: str, backend: str, blend: int) -> None:
    """The hull's own URI options, typed (:func:`keyword_arguments` reads this signature)."""


def _plates(rig: Rig, settings: HullSettings) -> list | None:
    """Each camera's background plate, where the silhouette method needs them."""
    if settings.silhouettes.method != "plate" and all(c.background is None for c in rig.cameras):
        return None
    return [read_plate(camera) for camera in rig.cameras]
