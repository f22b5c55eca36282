"""Writing the report: one CSV per sweep, markdown tables, and error-against-time plots."""

from __future__ import annotations

import csv
from pathlib import Path

from station.core.plotting import pyplot
from station.report.sweeps.common import Table

__all__ = ["markdown_table", "write_csv", "write_plot"]


def _cell(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.3e}"
    return str(value)


def markdown_table(table: Table) -> str:
    columns = list(table.rows[0]) if table.rows else []
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(row[c]) for c in columns) + " |" for row in table.rows]
    return "\n".join(lines)


def write_csv(folder: Path, table: Table) -> Path:
    path = folder / f"{table.name}.csv"
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(table.rows[0]))
        writer.writeheader()
        writer.writerows(table.rows)
    return path


def write_plot(folder: Path, table: Table) -> Path | None:
    """``DIR/NAME.png``: error against time, one series per value of the table's series column,
    log-log; None when the table wants no plot."""
    if table.plot is None or not table.rows:
        return None
    x, y, series = table.plot
    plt = pyplot()
    figure, axes = plt.subplots(figsize=(6, 4), dpi=110)
    for name in dict.fromkeys(row[series] for row in table.rows):
        rows = [row for row in table.rows if row[series] == name]
        axes.plot([r[x] for r in rows], [max(r[y], 1e-9) for r in rows], "o-", label=str(name))
        for row in rows if table.name == "presets" else ():
            axes.annotate(
                str(row[series]), (row[x], max(row[y], 1e-9)), textcoords="offset points", xytext=(5, 5)
            )
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel(x.replace("_", " "))
    axes.set_ylabel(y.replace("_", " "))
    axes.set_title(table.title, fontsize=10)
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    path = folder / f"{table.name}.png"
    figure.savefig(path)
    plt.close(figure)
    return path
