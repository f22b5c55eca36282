"""Fixtures of the loop's tests."""

from __future__ import annotations

import logging

import pytest


@pytest.fixture
def station_log(caplog):
    """The station's log records, caught on its own logger (which the CLI's ``configure``
    keeps from propagating to the root, where caplog listens)."""
    logger = logging.getLogger("station")
    propagate = logger.propagate
    logger.addHandler(caplog.handler)
    logger.propagate = False
    caplog.set_level(logging.DEBUG, logger="station")
    yield caplog
    logger.removeHandler(caplog.handler)
    logger.propagate = propagate
