"""Open any subject by its URI: the drivers' sources, and the visual hull of a rig (``hull://``),
which runs stages and so is opened here, above the drivers."""

from __future__ import annotations

from station.core.errors import StationError
from station.core.uri import parse_uri
from station.drivers import sources
from station.drivers.camera import Camera, DepthSource
from station.loop.hull_source import open_hull

__all__ = ["open_source", "open_subject"]

HULL = "hull"


def open_subject(text: str) -> DepthSource:
    """A subject source for ``text``, or a one-sentence error naming what is wrong with it."""
    uri = parse_uri(text)
    if uri.scheme == HULL:
        return open_hull(uri)
    if uri.scheme not in sources.SUBJECT_SCHEMES:
        known = ", ".join(f"{s}://" for s in (*sources.SUBJECT_SCHEMES, HULL))
        raise StationError(f"{text!r} is not a subject source; subject URIs start with {known}")
    return sources.open_subject(text)


def open_source(text: str) -> Camera | DepthSource:
    """A camera or a subject, whichever ``text`` names (:func:`station.drivers.sources.open_source`)."""
    return open_subject(text) if parse_uri(text).scheme == HULL else sources.open_source(text)
