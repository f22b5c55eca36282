"""``atomic_folder``: a folder appears whole or not at all, Ctrl-C included, and an existing one
is replaced only when asked."""

from __future__ import annotations

from pathlib import Path

import pytest

from station.core.atomic import atomic_folder
from station.core.errors import StationError


def _fill(work: Path, text: str) -> None:
    (work / "inner").mkdir()
    (work / "inner" / "a.txt").write_text(text)


def test_a_finished_folder_is_renamed_into_place(tmp_path):
    out = tmp_path / "deep" / "out"
    with atomic_folder(out) as work:
        assert work.parent == out.parent and work.name.startswith(".out.") and work.is_dir()
        assert not out.exists()
        _fill(work, "new")
    assert (out / "inner" / "a.txt").read_text() == "new"
    assert [path.name for path in out.parent.iterdir()] == ["out"]


def test_a_failure_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError, match="unplugged"), atomic_folder(tmp_path / "out") as work:
        _fill(work, "half")
        raise RuntimeError("camera unplugged")
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt), atomic_folder(tmp_path / "out") as work:
        _fill(work, "half")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_an_existing_folder_is_refused_and_kept(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(StationError, match=r"out already exists; choose a new folder$"):
        atomic_folder(out).__enter__()
    with pytest.raises(StationError, match=r"already exists; pick another$"):
        atomic_folder(out, advice="pick another").__enter__()
    assert [path.name for path in tmp_path.iterdir()] == ["out"]
    assert [path.name for path in out.iterdir()] == ["old.txt"]


def test_overwrite_replaces_the_old_folder_and_leaves_no_hidden_one(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with atomic_folder(out, overwrite=True) as work:
        assert (out / "old.txt").is_file()  # the old one stays until the new one is whole
        _fill(work, "new")
    assert [path.name for path in out.iterdir()] == ["inner"]
    assert [path.name for path in tmp_path.iterdir()] == ["out"]


def test_an_overwrite_that_fails_keeps_the_old_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_folder(out, overwrite=True) as work:
        _fill(work, "half")
        raise KeyboardInterrupt
    assert [path.name for path in tmp_path.iterdir()] == ["out"]
    assert (out / "old.txt").read_text() == "old"


def test_an_interrupted_swap_puts_the_old_folder_back(tmp_path, monkeypatch):
    """Ctrl-C after the old folder was set aside but before the new one arrived."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    rename, calls = Path.rename, []

    def interrupted(self, target):
        if Path(target) == out and self.name.startswith(".out.") and ".old." not in self.name:
            calls.append(self)
            raise KeyboardInterrupt  # the new folder's rename, once
        return rename(self, target)

    monkeypatch.setattr(Path, "rename", interrupted)
    with pytest.raises(KeyboardInterrupt), atomic_folder(out, overwrite=True) as work:
        _fill(work, "new")
    monkeypatch.undo()
    assert calls
    assert [path.name for path in tmp_path.iterdir()] == ["out"]
    assert (out / "old.txt").read_text() == "old"


def test_the_mode_is_the_new_folders(tmp_path):
    with atomic_folder(tmp_path / "keys", mode=0o700) as work:
        pass
    assert not work.exists()
    assert (tmp_path / "keys").stat().st_mode & 0o777 == 0o700
