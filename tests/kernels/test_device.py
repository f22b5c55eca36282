"""OpenCL device choice: GPU first, then the fastest CPU platform, unless overridden; the
rank cache that remembers the platforms' speeds, corrupt or not."""

import json

import pytest

import station.kernels.device as device
from station.core.errors import StationError
from station.kernels.device import DeviceInfo, cached_gflops, choose_device, list_devices, measure_fma_gflops
from tests.conftest import run_station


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


CORRUPT_RANK_CACHES = {
    "random bytes": bytes(range(256)) * 4,
    "a JSON list": b"[1]",
    "a figure that is a string": b'{"x|y|z": "fast"}',
    "a figure that is not finite": b'{"x|y|z": NaN}',
    "a negative figure": b'{"x|y|z": -3}',
    "a figure that is a yes": b'{"x|y|z": true}',
    "nesting past the parser's depth": b"[" * 100_000,
    "cut off": b'{"x|y|z": 12.',
}


def _cpu_devices() -> list[DeviceInfo]:
    return [d for d in list_devices() if "GPU" not in d.kind]


@pytest.mark.parametrize("content", [b"\x80\xff" + bytes(range(64)), b"[1]"], ids=["random bytes", "[1]"])
def test_station_devices_ignores_a_corrupt_rank_cache_with_one_warning_and_rewrites_it(
    tmp_path, monkeypatch, content
):
    """Through the CLI, as the user meets it (issue 16 §6): exit 0, one warning, a valid cache."""
    if len(_cpu_devices()) < 2 or len(_cpu_devices()) != len(list_devices()):
        pytest.skip("the rank cache is read only where two or more CPU platforms and no GPU are installed")
    rank = tmp_path / "opencl-rank.json"
    rank.write_bytes(content)
    monkeypatch.setenv("STATION_CACHE_DIR", str(tmp_path))
    done = run_station(["devices"])
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "fastest CPU platform" in done.stdout
    warnings = [line for line in done.stderr.splitlines() if line.startswith("station: warning:")]
    assert len(warnings) == 1 and "opencl-rank.json" in warnings[0], done.stderr
    figures = json.loads(rank.read_text())
    assert sorted(figures) == sorted(d.signature for d in list_devices())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["opencl-rank.json"]  # no temporary left


@pytest.fixture
def rank_cache(tmp_path, monkeypatch):
    """An empty cache folder of the test's own, no warnings yet, and a measurement that is 42 GFLOP/s."""
    monkeypatch.setenv("STATION_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(device, "_warned", set())
    monkeypatch.setattr(device, "measure_fma_gflops", lambda info, builtin: 42.0)
    return tmp_path / "opencl-rank.json"


@pytest.mark.parametrize("content", CORRUPT_RANK_CACHES.values(), ids=CORRUPT_RANK_CACHES.keys())
def test_a_corrupt_rank_cache_is_measured_again_and_rewritten_with_one_warning(rank_cache, caplog, content):
    rank_cache.write_bytes(content)
    with caplog.at_level("WARNING", logger="station.kernels.device"):
        assert choose_device([PIP_POCL, DEB_POCL], None)[0] == PIP_POCL  # both 42: the first
    assert [r.levelname for r in caplog.records] == ["WARNING"]
    assert "ignoring the OpenCL rank cache" in caplog.records[0].getMessage()
    assert json.loads(rank_cache.read_text()) == {PIP_POCL.signature: 42.0, DEB_POCL.signature: 42.0}


def test_a_folder_in_place_of_the_rank_cache_is_measured_with_one_warning(rank_cache, caplog):
    rank_cache.mkdir()
    with caplog.at_level("WARNING", logger="station.kernels.device"):
        assert cached_gflops(PIP_POCL) == 42.0
        assert cached_gflops(DEB_POCL) == 42.0
    assert len(caplog.records) == 1 and "Is a directory" in caplog.records[0].getMessage()


def test_a_valid_rank_cache_is_used_as_it_is(rank_cache, monkeypatch, caplog):
    rank_cache.write_text(json.dumps({PIP_POCL.signature: 36, DEB_POCL.signature: 282.5}))
    monkeypatch.setattr(device, "measure_fma_gflops", None)  # never measured
    with caplog.at_level("DEBUG", logger="station.kernels.device"):
        assert choose_device([PIP_POCL, DEB_POCL], None)[0] == DEB_POCL
    assert not caplog.records


def test_the_rank_cache_is_replaced_whole_or_not_at_all(rank_cache, monkeypatch):
    """A write that fails half-way leaves the old cache as it was and no temporary beside it."""
    rank_cache.write_text(json.dumps({DEB_POCL.signature: 282.5}))

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("os.replace", full_disk)
    assert cached_gflops(PIP_POCL) == 42.0
    assert json.loads(rank_cache.read_text()) == {DEB_POCL.signature: 282.5}
    assert [p.name for p in rank_cache.parent.iterdir()] == ["opencl-rank.json"]
