"""OpenCL kernels (installed as ``station.kernels``): the ``*.cl`` sources and the thin layer
that picks a device, builds and caches programs, and runs them on arrays and build options.
They import only :mod:`station.core`; the stages pack their objects into the arrays.
"""
