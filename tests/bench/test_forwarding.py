"""``station bench NAME …`` runs the benchmark's module with every word after NAME, so that a
benchmark's own options (``--clients``, ``--frames``, ``--against``) reach it, and the
benchmark's parser, not the station's, refuses what it does not know."""

import subprocess
import sys

import pytest

from station.cli import main
from tests.conftest import run_station


@pytest.fixture
def runs(monkeypatch) -> list[list[str]]:
    """The argv of each process ``station bench`` would start, none started; the console is
    left as it was (``main`` would set it up for ``-v``/``-q``)."""
    started: list[list[str]] = []

    def run(argv, check):
        started.append(list(argv))
        return subprocess.CompletedProcess(argv, 0)

    monkeypatch.setattr("station.cli.tools.subprocess.run", run)
    monkeypatch.setattr("station.cli.configure", lambda verbosity: None)
    return started


def test_the_words_after_the_name_reach_the_module_as_given(runs):
    assert main(["bench", "sources", "--repeats", "1"]) == 0
    assert main(["bench", "web", "--clients", "200", "--against", "ff6ed47", "--seconds=3", "-q"]) == 0
    assert runs == [
        [sys.executable, "-m", "station.bench.fake_sources", "--repeats", "1"],
        [
            sys.executable,
            *("-m", "station.bench.web_wall"),
            *("--clients", "200", "--against", "ff6ed47", "--seconds=3", "-q"),
        ],
    ]


def test_the_options_before_the_name_come_first(runs):
    assert main(["-v", "bench", "--repeats", "2", "-qq", "loop", "--frames", "60"]) == 0
    module = [sys.executable, "-m", "station.bench.live_loop"]
    assert runs == [[*module, "--repeats", "2", "-q", "-q", "-v", "--frames", "60"]]


def test_other_commands_still_refuse_stray_words():
    done = run_station(["devices", "--frames", "60"])
    assert done.returncode == 2 and "unrecognized arguments: --frames 60" in done.stderr


def test_the_benchmark_refuses_an_option_it_does_not_know():
    done = run_station(["bench", "sources", "--clients", "3"])
    assert done.returncode == 2
    assert "unrecognized arguments: --clients 3" in done.stderr
    assert "Traceback" not in done.stderr
