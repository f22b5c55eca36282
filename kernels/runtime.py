"""One OpenCL context and queue per process, on the device :mod:`kernels.device` picks, and a program cache.

Programs are built once per (source file, build options) and kept; the build time of
each is recorded in ``build_ms`` so benchmarks can report it.
"""

from __future__ import annotations

import time
from importlib import resources

import pyopencl as cl

from kernels.device import DeviceInfo, select_device

__all__ = ["Runtime", "runtime"]


class Runtime:
    """A context, an in-order queue and the programs built on them."""

    def __init__(self, device: DeviceInfo) -> None:
        self.device = device
        self.context = cl.Context([device.open()])
        # Profiling lets benchmarks separate a kernel's own time from the host's packing and
        # transfers; it costs nothing measurable on PoCL.
        self.queue = cl.CommandQueue(self.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
        self._programs: dict[tuple[str, tuple[str, ...]], cl.Program] = {}
        self.build_ms: dict[tuple[str, tuple[str, ...]], float] = {}

    def program(self, source: str, options: tuple[str, ...] = ()) -> cl.Program:
        """The built program for ``kernels/<source>`` with ``options``, built on first use."""
        key = (source, tuple(options))
        if key not in self._programs:
            text = resources.files("kernels").joinpath(source).read_text()
            start = time.perf_counter()
            self._programs[key] = cl.Program(self.context, text).build(options=list(options))
            self.build_ms[key] = (time.perf_counter() - start) * 1e3
        return self._programs[key]


_runtime: Runtime | None = None


def runtime() -> Runtime:
    """The process-wide runtime on the selected device (announced once on stderr)."""
    global _runtime
    if _runtime is None:
        _runtime = Runtime(select_device())
    return _runtime
