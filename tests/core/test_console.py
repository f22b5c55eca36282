"""The stderr console: log lines, and bars that never take a result off stdout."""

import io
import logging

import pytest
from rich.console import Console

from station.core import console as console_module
from station.core.console import StatusLine, configure, progress


@pytest.fixture
def configured(monkeypatch):
    """The console as the CLI sets it up (verbosity 0), undone afterwards."""
    root = logging.getLogger("station")
    handlers, level, propagate = root.handlers[:], root.level, root.propagate
    monkeypatch.setattr(console_module, "_show_progress", False)
    configure(0)
    yield
    root.handlers[:], root.level, root.propagate = handlers, level, propagate


def test_without_configure_a_bar_prints_nothing(capsys, monkeypatch):
    monkeypatch.setattr(console_module, "_show_progress", False)
    with progress(2, "job") as bar:
        bar.step("first")
        bar.step("second")
    assert capsys.readouterr().err == ""


def test_in_a_log_each_named_step_is_one_line_and_a_bare_move_none(configured, capsys):
    with progress(3, "job") as bar:
        bar.advance(0, "loading")
        bar.step()
        bar.step("fitting")
        bar.step("writing")
    assert capsys.readouterr().err.splitlines() == ["job 0/3 loading", "job 2/3 fitting", "job 3/3 writing"]


def test_a_warning_is_one_prefixed_line_on_stderr(configured, capsys):
    logging.getLogger("station.somewhere").warning("the probe is stale")
    captured = capsys.readouterr()
    assert captured.err == "station: warning: the probe is stale\n" and captured.out == ""


def test_results_printed_under_a_live_bar_stay_on_a_piped_stdout(configured, capsys, monkeypatch):
    terminal = io.StringIO()
    monkeypatch.setattr(console_module, "console", Console(file=terminal, force_terminal=True, width=80))
    with progress(1, "job") as bar:
        print("the table")
        bar.step("done")
    assert capsys.readouterr().out == "the table\n"
    assert "the table" not in terminal.getvalue() and "job" in terminal.getvalue()


def test_results_printed_under_the_status_line_stay_on_a_piped_stdout(configured, capsys, monkeypatch):
    """The web wall's URL is printed while the live loop's status line is up."""
    terminal = io.StringIO()
    monkeypatch.setattr(console_module, "console", Console(file=terminal, force_terminal=True, width=80))
    monkeypatch.setattr(console_module, "_show_progress", True)
    with StatusLine() as status:
        status.show("12 frames, 30.0 fps")
        print("http://127.0.0.1:8080/")
    assert capsys.readouterr().out == "http://127.0.0.1:8080/\n"
    assert "127.0.0.1" not in terminal.getvalue()
