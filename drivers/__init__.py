"""Sources of frames: simulated fakes, fixture replay and image folders.

Open any source by URI with :func:`station.drivers.sources.open_camera` or
:func:`station.drivers.sources.open_subject`. Drivers produce :mod:`station.core.frames` objects and
never import pipeline stages.
"""
