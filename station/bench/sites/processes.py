"""The benchmark's processes: :class:`Child`, one process with its stdout and stderr in files
the benchmark reads as the process writes them, and :class:`Processes`, which stops every one
when the benchmark ends, whatever happened; :func:`wait_for` polls for what a process writes."""

from __future__ import annotations

import contextlib
import json
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from station.bench.sites.plan import START_TIMEOUT_S
from station.core.errors import StationError

__all__ = ["Child", "Processes", "wait_for"]


class Child:
    """One process the benchmark started; its stdout and stderr go to files in ``folder``."""

    def __init__(self, name: str, argv: Sequence[str], folder: Path, *, stdin: bool = False) -> None:
        self.name = name
        self.out, self.err = folder / f"{name}.out", folder / f"{name}.err"
        with self.out.open("w") as out, self.err.open("w") as err:
            self.started_s = time.time()
            self.process = subprocess.Popen(
                list(argv),
                stdout=out,
                stderr=err,
                stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                text=True,
            )

    def lines(self) -> list[str]:
        """The whole lines it has written to stdout so far."""
        text = self.out.read_text(errors="replace")
        return text.splitlines() if text.endswith("\n") else text.splitlines()[:-1]

    def records(self, kind: str) -> list[dict[str, Any]]:
        """The ``KIND {json}`` lines a child role wrote
        (:class:`~station.bench.sites.role_io.Output`), in order."""
        found = []
        for line in self.lines():
            name, _, body = line.partition(" ")
            if name == kind:
                found.append(json.loads(body))
        return found

    def stderr(self) -> str:
        return self.err.read_text(errors="replace")

    def failed(self, what: str) -> StationError:
        tail = "\n".join(self.stderr().splitlines()[-8:])
        code = self.process.poll()
        state = "is still running" if code is None else f"exited with code {code}"
        return StationError(f"{self.name} {state} {what}; its stderr ends:\n{tail}")

    def wait_line(self, prefix: str, timeout_s: float = START_TIMEOUT_S) -> str:
        """The first stdout line starting with ``prefix``, once it is written."""
        return wait_for(
            lambda: next((line for line in self.lines() if line.startswith(prefix)), None),
            timeout_s,
            self,
            f"before it printed {prefix!r}",
        )

    def wait_record(
        self, kind: str, timeout_s: float, where: Callable[[dict[str, Any]], bool] = lambda record: True
    ) -> dict[str, Any]:
        """The first ``kind`` record (:meth:`records`) that ``where`` accepts, once it is written."""
        return wait_for(
            lambda: next((r for r in self.records(kind) if where(r)), None),
            timeout_s,
            self,
            f"before it wrote its {kind} record",
        )

    def wait_exit(self, timeout_s: float) -> None:
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise self.failed(f"after {timeout_s:.0f} s") from None
        if code != 0:
            raise self.failed("")

    def send(self, line: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM (each process here ends cleanly on it, writing its summary), then SIGKILL."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.process.stdin is not None:
            with contextlib.suppress(OSError):
                self.process.stdin.close()

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


class Processes:
    """The benchmark's processes: each is stopped when the block ends, whatever happened."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.children: list[Child] = []

    def start(self, name: str, argv: Sequence[str], *, stdin: bool = False) -> Child:
        name = f"{len(self.children):02d}-{name}"
        self.children.append(Child(name, argv, self.folder, stdin=stdin))
        return self.children[-1]

    def __enter__(self) -> Processes:
        return self

    def __exit__(self, *exc: object) -> None:
        running = [child for child in self.children if child.process.poll() is None]
        for child in running:
            child.process.terminate()
        for child in running:
            child.stop(timeout_s=5.0)


def wait_for(find: Callable[[], Any], timeout_s: float, child: Child | None, what: str) -> Any:
    """What ``find`` returns once it is not None, polled every 50 ms; a :class:`StationError`
    naming ``what`` if ``child`` (when given) exits first or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while True:
        found = find()
        if found is not None:
            return found
        if child is not None and child.process.poll() is not None:
            found = find()  # it may have written it just before exiting
            if found is not None:
                return found
            raise child.failed(what)
        if time.monotonic() > deadline:
            if child is not None:
                raise child.failed(f"{what} in {timeout_s:.0f} s")
            raise StationError(f"timed out after {timeout_s:.0f} s {what}")
        time.sleep(0.05)
