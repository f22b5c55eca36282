"""The CLI sets the station's log level and handler (``-v``/``-q``) and whether progress shows;
each test here puts them back, so that tests elsewhere still see the station's log records
through pytest's caplog and no progress bars they did not ask for."""

import logging
from collections.abc import Iterator

import pytest

from station.core import console


@pytest.fixture(autouse=True)
def _restore_station_console(monkeypatch) -> Iterator[None]:
    logger = logging.getLogger("station")
    saved = (logger.handlers[:], logger.level, logger.propagate)
    monkeypatch.setattr(console, "_show_progress", console._show_progress)  # put back at teardown
    yield
    logger.handlers[:], logger.level, logger.propagate = saved
