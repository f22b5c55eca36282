"""The tree stays easy to live in: small modules and functions, and tests that mirror the packages."""

import ast
import importlib

import pytest

from station.core.checkout import CHECKOUT, TESTS

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
SOURCES = sorted(
    path for folder in ("station", "drivers", "kernels") for path in (CHECKOUT / folder).rglob("*.py")
)
"""Every module once: station/drivers and station/kernels are links to the top-level folders,
which rglob does not follow."""


def test_modules_and_functions_stay_small():
    too_long = []
    for path in SOURCES:
        text = path.read_text(encoding="utf-8")
        where = path.relative_to(CHECKOUT)
        if len(text.splitlines()) > MAX_MODULE_LINES:
            too_long.append(f"{where}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    too_long.append(f"{where}:{node.lineno} {node.name}: {length} lines")
    assert len(SOURCES) > 50 and not too_long


def test_every_package_has_its_tests_folder():
    packages = {path.name for path in (CHECKOUT / "station").iterdir() if (path / "__init__.py").is_file()}
    assert packages and packages <= {path.name for path in TESTS.iterdir() if path.is_dir()}


def test_the_wheel_takes_every_package_and_no_generic_top_level_one():
    """What ``pip install .`` packs (setuptools' find over the checkout, links followed)."""
    setuptools = pytest.importorskip("setuptools", reason="setuptools is not installed")
    found = set(setuptools.find_packages(str(CHECKOUT), include=["station*"]))
    on_disk = {
        ".".join(path.parent.relative_to(CHECKOUT).parts)
        for folder in ("station", "drivers", "kernels")
        for path in (CHECKOUT / folder).rglob("__init__.py")
    }
    expected = {name if name.startswith("station") else f"station.{name}" for name in on_disk}
    assert found == expected and {"station.drivers", "station.kernels", "station.hdr.response"} <= found


def test_every_benchmark_imports():
    """Benchmarks are not run in the tests, but an API they call that moved must fail here."""
    bench = CHECKOUT / "station" / "bench"
    modules = [path.stem for path in bench.glob("*.py")]
    packages = [path.parent.name for path in bench.glob("*/__main__.py")]  # run as python -m
    names = sorted(modules + [f"{name}.__main__" for name in packages])
    for name in names:
        importlib.import_module(f"station.bench.{name}")
    assert len(names) > 5
