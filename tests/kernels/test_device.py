"""OpenCL device choice: GPU first, then the fastest CPU platform, unless overridden."""

import pytest

import station.kernels.device as device
from station.core.errors import StationError
from station.kernels.device import DeviceInfo, choose_device, list_devices, measure_fma_gflops


def _dev(platform, kind, version="OpenCL 3.0 X", name="dev", units=2, index=0):
    return DeviceInfo(index, 0, platform, version, name, kind, units)


PIP_POCL = _dev(
    "Portable Computing Language", "ALL | CPU", "OpenCL 3.0 PoCL 3.0-rc2  Linux", "cpu-a", index=0
)
DEB_POCL = _dev(
    "Portable Computing Language", "ALL | CPU", "OpenCL 3.0 PoCL 3.1+debian  Linux", "cpu-b", index=1
)
GPU = _dev("NVIDIA CUDA", "GPU", "OpenCL 3.0 CUDA 13", "H100", units=132, index=2)
SPEED = {PIP_POCL: 36.0, DEB_POCL: 282.0}


def test_a_gpu_comes_first():
    chosen, reason = choose_device([PIP_POCL, DEB_POCL, GPU], None, SPEED.__getitem__)
    assert chosen == GPU and "GPU" in reason


def test_the_fastest_cpu_platform_wins():
    chosen, reason = choose_device([PIP_POCL, DEB_POCL], None, SPEED.__getitem__)
    assert chosen == DEB_POCL and "282 GFLOP/s" in reason


def test_a_single_device_needs_no_benchmark():
    def never(_):
        raise AssertionError("should not measure")

    assert choose_device([PIP_POCL], None, never)[0] == PIP_POCL


def test_an_override_picks_by_name_and_index():
    assert choose_device([PIP_POCL, DEB_POCL, GPU], "3.0-rc2", SPEED.__getitem__)[0] == PIP_POCL
    assert choose_device([PIP_POCL, DEB_POCL, GPU], "portable:1", SPEED.__getitem__)[0] == DEB_POCL
    with pytest.raises(StationError, match="no OpenCL device matches 'AMD'"):
        choose_device([PIP_POCL], "AMD", SPEED.__getitem__)
    with pytest.raises(StationError, match="numbered from 0"):
        choose_device([PIP_POCL], "portable:5", SPEED.__getitem__)


def test_no_device_is_a_clear_error():
    with pytest.raises(StationError, match="no OpenCL device found"):
        choose_device([], None)


def test_the_choice_is_logged_once(monkeypatch, caplog):
    monkeypatch.setattr(device, "_selected", {})
    monkeypatch.setattr(device, "list_devices", lambda: [PIP_POCL, GPU])
    monkeypatch.delenv(device.ENV_VAR, raising=False)
    with caplog.at_level("INFO", logger="station.kernels.device"):
        assert device.select_device() == GPU
        assert device.select_device() == GPU
    assert sum("OpenCL:" in record.getMessage() for record in caplog.records) == 1


def test_the_environment_variable_overrides(monkeypatch):
    monkeypatch.setattr(device, "_selected", {})
    monkeypatch.setattr(device, "list_devices", lambda: [PIP_POCL, GPU])
    monkeypatch.setenv(device.ENV_VAR, "rc2")
    assert device.select_device() == PIP_POCL


def test_every_installed_platform_runs_the_probe_kernel():
    devices = list_devices()
    if not devices:
        pytest.skip("no OpenCL platform installed")
    for info in devices:
        assert measure_fma_gflops(info, global_size=256, iterations=64) > 0


def test_a_preference_is_passed_explicitly_and_the_variable_wins(monkeypatch):
    """The config's [kernels] device reaches select_device as an argument; STATION_CL_DEVICE,
    the operator's override, wins over it."""
    monkeypatch.setattr(device, "_selected", {})
    monkeypatch.setattr(device, "list_devices", lambda: [PIP_POCL, DEB_POCL, GPU])
    monkeypatch.delenv(device.ENV_VAR, raising=False)
    assert device.select_device("3.1+debian") == DEB_POCL
    assert device.select_device() == GPU
    monkeypatch.setenv(device.ENV_VAR, "rc2")
    assert device.select_device("3.1+debian") == PIP_POCL
