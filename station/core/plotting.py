"""matplotlib for writing plot files, imported only when a plot is drawn: pyplot costs ~180 ms
to import, which every ``station`` command would otherwise pay."""

from __future__ import annotations

from types import ModuleType

__all__ = ["pyplot"]


def pyplot() -> ModuleType:
    """``matplotlib.pyplot`` on the Agg backend: files only, no display on a capture station."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
