"""Sources of frames: simulated fakes, fixture replay and image folders.

Open any source by URI with :func:`drivers.sources.open_camera` or
:func:`drivers.sources.open_subject`. Drivers produce :mod:`station.frames` objects and
never import pipeline stages.
"""
