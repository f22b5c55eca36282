"""``station bench dynamics``: a Site A that moves, measured against the fake camera's truth
over time (see :mod:`station.bench.dynamics.__main__`)."""
