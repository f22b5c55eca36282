"""Sources of frames (installed as ``station.drivers``): cameras for brackets and depth
sources for the subject, simulated fakes that know their truth, fixture replay and files.

Open any source by URI with :func:`station.drivers.sources.open_camera` or
:func:`station.drivers.sources.open_subject`. Drivers hand over :mod:`station.core.frames`
objects and import only :mod:`station.core`, never a stage.
"""
