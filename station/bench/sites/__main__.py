"""``python -m station.bench.sites``: the benchmark (``station bench sites`` starts it so), or,
with the hidden ``--child ROLE``, one of its own processes (:mod:`station.bench.sites.roles`)."""

from __future__ import annotations

from station.bench.sites.run import main

if __name__ == "__main__":
    main()
