"""One OpenCL context per device, on the device :mod:`station.kernels.device` picks for a
preference, a queue per thread, and a program cache.

The live loop lights and shades in separate threads; each thread's kernels go to its own
in-order queue, so one thread's ``finish`` never waits for the other's work.

Programs are built once per (source file, build options) and kept; the build time of
each is recorded in ``build_ms`` so benchmarks can report it.
"""

from __future__ import annotations

import threading
import time
from importlib import resources

import pyopencl as cl

from station.kernels.device import DeviceInfo, select_device

__all__ = ["Runtime", "runtime"]


class Runtime:
    """A context, in-order queues (one per thread) and the programs built on them."""

    def __init__(self, device: DeviceInfo) -> None:
        self.device = device
        self.context = cl.Context([device.open()])
        self._local = threading.local()
        self._lock = threading.Lock()
        self._programs: dict[tuple[str, tuple[str, ...]], cl.Program] = {}
        self.build_ms: dict[tuple[str, tuple[str, ...]], float] = {}

    @property
    def queue(self) -> cl.CommandQueue:
        """The calling thread's queue. Profiling lets benchmarks separate a kernel's own time
        from the host's packing and transfers; it costs nothing measurable on PoCL."""
        queue = getattr(self._local, "queue", None)
        if queue is None:
            queue = cl.CommandQueue(self.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
            self._local.queue = queue
        return queue

    def program(
        self,
        source: str,
        options: tuple[str, ...] = (),
        prelude: tuple[str, ...] = (),
        generated: str = "",
    ) -> cl.Program:
        """The built program for ``kernels/<source>`` with ``options``, built on first use, with the
        ``prelude`` files (definitions several kernels share) and then the ``generated`` source
        (code written for one build, such as an unrolled power) put before it as text, so that
        OpenCL's own program caches see every line they compile."""
        key = (source, (*options, *prelude, generated))
        with self._lock:
            if key not in self._programs:
                folder = resources.files("station.kernels")
                files = [folder.joinpath(name).read_text() for name in prelude]
                text = "".join([*files, generated, folder.joinpath(source).read_text()])
                start = time.perf_counter()
                self._programs[key] = cl.Program(self.context, text).build(options=list(options))
                self.build_ms[key] = (time.perf_counter() - start) * 1e3
            return self._programs[key]


_runtimes: dict[DeviceInfo, Runtime] = {}
_runtimes_lock = threading.Lock()


def runtime(device: str | None = None) -> Runtime:
    """The process-wide runtime on the device that ``device`` names (see
    :func:`station.kernels.device.select_device`; None: the automatic choice)."""
    with _runtimes_lock:
        info = select_device(device)
        if info not in _runtimes:
            _runtimes[info] = Runtime(info)
        return _runtimes[info]
