"""Open Site B's lighting by its URI: Site A live, or a recorded lighting stream.

=================================  =============================================================
``tcp://HOST:PORT``, ``ipc://PATH``  :class:`~.subscriber.LightingSubscriber` (``[sites] keys``)
``replay://DIR?stream=NAME``         :class:`~station.drivers.replay.ReplayLighting`
=================================  =============================================================
"""

from __future__ import annotations

from contextlib import AbstractContextManager

from station.core.errors import StationError
from station.core.uri import keyword_arguments, parse_uri
from station.drivers.replay import ReplayLighting
from station.loop.settings import SitesSettings
from station.loop.sites.keys import SubscriberKeys
from station.loop.sites.remote_worker import MessageSource
from station.loop.sites.subscriber import LightingSubscriber

__all__ = ["open_lighting"]


def open_lighting(
    text: str, sites: SitesSettings, option: str = "--lighting"
) -> AbstractContextManager[MessageSource]:
    """The lighting source ``text`` names (a context manager that closes it); ``option``: the
    command-line option it came from, for the refusals."""
    if text.startswith(("tcp://", "ipc://")):
        keys = SubscriberKeys.load(sites.keys) if sites.keys else None
        return LightingSubscriber(text, sites, keys, option=option)
    uri = parse_uri(text)
    if uri.scheme == "replay" and uri.target:
        return ReplayLighting(uri.target, **keyword_arguments(uri, ReplayLighting))
    raise StationError(
        f"{option} {text!r} is not a lighting source; give Site A's tcp://HOST:PORT or a recorded "
        "replay://DIR?stream=lighting"
    )
