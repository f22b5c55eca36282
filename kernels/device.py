"""Pick the OpenCL device: a GPU first, then the fastest CPU platform, unless told otherwise.

``[kernels] device`` in the config, or ``STATION_CL_DEVICE`` over it, overrides the choice with
a case-insensitive piece of the platform or device name, optionally followed by
``:N`` for the N-th matching device, e.g. ``PoCL 3.1`` or ``NVIDIA:0``. CPU platforms
are ranked by a measured FMA throughput (``fma_probe.cl``), which is cached per
platform/driver signature in ``opencl-rank.json`` in the station's cache folder
(:func:`station.core.cache.cache_dir`), rewritten whole or not at all; a corrupt one is
ignored with one warning and measured again. The choice is logged once per process.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from station.core.cache import cache_dir
from station.core.errors import StationError
from station.core.formats import save_json

__all__ = ["ENV_VAR", "DeviceInfo", "choose_device", "list_devices", "measure_fma_gflops", "select_device"]

logger = logging.getLogger(__name__)

ENV_VAR = "STATION_CL_DEVICE"


@dataclass(frozen=True)
class DeviceInfo:
    """One OpenCL device, identified by its platform and device indices."""

    platform_index: int
    device_index: int
    platform: str
    platform_version: str
    device: str
    kind: str
    compute_units: int

    @property
    def signature(self) -> str:
        return f"{self.platform}|{self.platform_version}|{self.device}"

    @property
    def float_lanes(self) -> int:
        """Pixels per work-item for the vector kernels: 16 where PoCL targets AVX-512 (it names
        the device after its LLVM target, 25% faster than 8 there), else 8 (pip's PoCL 3.0
        cannot compile float16 for its generic x86-64 target)."""
        return 16 if "avx512" in self.device else 8

    def describe(self) -> str:
        kind = self.kind.split("|")[-1].strip()
        return f"{self.device} ({kind}) on {self.platform_version.split('  ')[0].strip()}"

    def open(self):
        import pyopencl as cl

        return cl.get_platforms()[self.platform_index].get_devices()[self.device_index]


def list_devices() -> list[DeviceInfo]:
    """Every OpenCL device pyopencl can see; an empty list when there is no OpenCL at all."""
    try:
        import pyopencl as cl

        platforms = cl.get_platforms()
    except Exception:
        return []
    found = []
    for p, platform in enumerate(platforms):
        try:
            devices = platform.get_devices()
        except Exception:
            continue
        for d, device in enumerate(devices):
            found.append(
                DeviceInfo(
                    platform_index=p,
                    device_index=d,
                    platform=platform.name,
                    platform_version=platform.version,
                    device=device.name.strip(),
                    kind=cl.device_type.to_string(device.type),  # type: ignore[operator]  # a stub slip
                    compute_units=int(device.max_compute_units),
                )
            )
    return found


def measure_fma_gflops(
    info: DeviceInfo, *, builtin: bool = False, global_size: int = 4096, iterations: int = 2048
) -> float:
    """Single-precision multiply-add GFLOP/s of a device (``kernels/fma_probe.cl``): the best
    of eight runs, since a peak is what the device reaches when nothing else on a shared
    machine gets in the way. ``builtin`` times the fma() builtin instead, for ranking."""
    import pyopencl as cl

    context = cl.Context([info.open()])
    queue = cl.CommandQueue(context)
    source = resources.files("station.kernels").joinpath("fma_probe.cl").read_text()
    options = [f"-DLANES={info.float_lanes}", f"-DBUILTIN={int(builtin)}", "-cl-mad-enable"]
    program = cl.Program(context, source).build(options=options)
    kernel = cl.Kernel(program, "fma_probe")
    out = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, 4 * global_size)
    kernel.set_args(out, np.float32(0.999), np.float32(0.001), np.int32(iterations))
    best = np.inf
    for _ in range(8):
        start = time.perf_counter()
        cl.enqueue_nd_range_kernel(queue, kernel, (global_size,), None).wait()
        best = min(best, time.perf_counter() - start)
    return global_size * iterations * 8 * info.float_lanes * 2 / best / 1e9


def _ranking_cache() -> Path:
    return cache_dir() / "opencl-rank.json"


_warned: set[Path] = set()
"""Rank caches already warned about in this process: one warning however many devices it ranks."""


def _read_ranking(path: Path) -> dict[str, float]:
    """The GFLOP/s figures in the rank cache: a JSON object of finite, non-negative numbers by
    device signature. Anything else (random bytes, ``[1]``, a string for a figure, a folder)
    is ignored with one warning, so the platforms are measured again and the file rewritten."""
    try:
        cache = json.loads(path.read_bytes())
    except FileNotFoundError:
        return {}
    except OSError as error:
        return _ignored(path, error.strerror or type(error).__name__)
    except (ValueError, RecursionError):  # JSON and UTF-8 errors are ValueErrors
        return _ignored(path, "not JSON")
    if not isinstance(cache, dict) or not all(_is_figure(value) for value in cache.values()):
        return _ignored(path, "not a JSON object of GFLOP/s figures")
    return {signature: float(value) for signature, value in cache.items()}


def _ignored(path: Path, why: str) -> dict[str, float]:
    """No figures, and a warning the first time ``path`` is found unusable in this process."""
    if path not in _warned:
        _warned.add(path)
        logger.warning("ignoring the OpenCL rank cache %s (%s); measuring the platforms again", path, why)
    return {}


def _is_figure(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and 0 <= value < float("inf")


def cached_gflops(info: DeviceInfo) -> float:
    """:func:`measure_fma_gflops` of the fma() builtin (the ranking), remembered across runs
    for the same platform and driver; the cache is rewritten whole or not at all."""
    path = _ranking_cache()
    cache = _read_ranking(path)
    if info.signature not in cache:
        try:
            measured = measure_fma_gflops(info, builtin=True)
        except Exception:
            measured = 0.0
        cache[info.signature] = measured if _is_figure(measured) else 0.0  # a NaN: measured again every run
        try:
            save_json(path, cache, indent=1)
        except OSError as error:
            logger.debug("cannot write the OpenCL rank cache %s (%s); going on without it", path, error)
    return cache[info.signature]


def choose_device(
    devices: list[DeviceInfo], preference: str | None, speed: Callable[[DeviceInfo], float] = cached_gflops
) -> tuple[DeviceInfo, str]:
    """The device to use and why, from ``devices`` and an optional override."""
    if not devices:
        raise StationError("no OpenCL device found; install pocl-binary-distribution or a GPU driver")
    if preference:
        text, _, index = preference.partition(":")
        matches = [
            d for d in devices if text.lower() in f"{d.platform} {d.platform_version} {d.device}".lower()
        ]
        if not matches:
            names = "; ".join(d.describe() for d in devices)
            raise StationError(f"no OpenCL device matches {preference!r}; there are: {names}")
        try:
            chosen = matches[int(index) if index else 0]
        except (ValueError, IndexError):
            raise StationError(
                f"{preference!r}: there are {len(matches)} matching devices, numbered from 0"
            ) from None
        return chosen, f"chosen by {preference!r}"
    gpus = [d for d in devices if "GPU" in d.kind]
    if gpus:
        return max(gpus, key=lambda d: d.compute_units), "first choice: a GPU"
    if len(devices) == 1:
        return devices[0], "the only device"
    rated = [(speed(d), d) for d in devices]
    gflops, best = max(rated, key=lambda pair: pair[0])
    return best, f"fastest CPU platform, {gflops:.0f} GFLOP/s FMA"


_selected: dict[str | None, DeviceInfo] = {}


def select_device(preference: str | None = None) -> DeviceInfo:
    """The device for ``preference`` (a piece of a platform or device name, ``:N`` for the N-th
    match; None picks automatically), chosen once per process and logged.

    ``STATION_CL_DEVICE``, when set, wins over ``preference``: it is the operator's override
    of whatever a config file asks for.
    """
    wanted = os.environ.get(ENV_VAR) or preference or None
    if wanted not in _selected:
        chosen, reason = choose_device(list_devices(), wanted)
        logger.info("OpenCL: %s (%s)", chosen.describe(), reason)
        _selected[wanted] = chosen
    return _selected[wanted]
