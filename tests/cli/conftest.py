"""The CLI sets the station's log level and handler (``-v``/``-q``); each test here puts them
back, so that tests elsewhere still see the station's log records through pytest's caplog."""

import logging
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True)
def _restore_station_logging() -> Iterator[None]:
    logger = logging.getLogger("station")
    saved = (logger.handlers[:], logger.level, logger.propagate)
    yield
    logger.handlers[:], logger.level, logger.propagate = saved
