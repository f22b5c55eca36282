"""Part 7's last faults: a subscriber and a publisher holding the wrong key; whether the
handshake refused them, how fast, and what each site logged."""

from __future__ import annotations

import re
import shutil
import textwrap
import time
from pathlib import Path

from station.bench.sites.launch import start_site_a, start_subscriber
from station.bench.sites.processes import Processes
from station.loop.sites.keys import make_keys

__all__ = ["key_faults"]


def _key_folders(folder: Path, keys: Path) -> tuple[Path, Path]:
    """A Site B folder whose own pair is not on Site A's allow list (Site A's public key right), and
    a Site A folder whose pair is not the one Site B expects (Site B's key on its allow list)."""
    other = make_keys(folder / "other-keys")
    wrong_b = folder / "wrong-b"
    shutil.copytree(other / "site-b", wrong_b)
    shutil.copy(keys / "site-b" / "publisher.key", wrong_b / "publisher.key")
    wrong_a = folder / "wrong-a"
    shutil.copytree(make_keys(folder / "third-keys") / "site-a", wrong_a)
    shutil.copy(keys / "site-a" / "subscribers" / "site-b.key", wrong_a / "subscribers" / "site-b.key")
    return wrong_b, wrong_a


def key_faults(procs: Processes, keys: Path, config: Path) -> list[list[str]]:
    """The wrong keys' rows of table 7: each case's Site A and subscriber started together."""
    wrong_b, wrong_a = _key_folders(procs.folder, keys)
    cases = [
        (
            "subscriber with a wrong key",
            keys / "site-a",
            wrong_b,
            "is not on the allow list",
            "refused this Site B",
        ),
        (
            "publisher with a wrong key",
            wrong_a,
            keys / "site-b",
            "failed the CURVE handshake",
            "handshake with Site A",
        ),
    ]
    started = []
    for index, (_, site_a_keys, site_b_keys, _, _) in enumerate(cases):
        site_a, address = start_site_a(procs, f"keys-a{index}", site_a_keys, config)
        started.append(
            (site_a, start_subscriber(procs, f"keys-b{index}", address, config, site_b_keys, "decode"))
        )
    rows = []
    try:
        for (label, _, _, site_a_says, site_b_says), (site_a, subscriber) in zip(cases, started, strict=True):
            refused = subscriber.wait_record("refused", 20.0)
            begun = subscriber.wait_record("started", 1.0)
            time.sleep(0.5)
            a_log = _log_line(site_a.stderr(), site_a_says)
            b_log = _log_line(subscriber.stderr(), site_b_says)
            received = len(subscriber.records("msg"))
            rows += [
                [
                    label,
                    "refused",
                    f"{'yes' if received == 0 else 'no'}: {received} messages received; the handshake failed "
                    f"{1e3 * (refused['time'] - begun['time']):.0f} ms after the subscriber began to connect",
                ],
                ["", "logged by Site A", a_log],
                ["", "logged by Site B", b_log],
            ]
    finally:
        for site_a, subscriber in started:
            subscriber.stop()
            site_a.stop()
    return rows


def _log_line(text: str, wanted: str) -> str:
    """The first line of ``text`` holding ``wanted``, shortened, its keys elided."""
    line = next((line for line in text.splitlines() if wanted in line), None)
    if line is None:
        return f"no: nothing with {wanted!r} on stderr"
    line = re.sub(r"key \S{40}", "key …", line.removeprefix("station: "))
    return f"yes: {textwrap.shorten(line, 100, placeholder=' …')}"
