"""Writing the report: one CSV per sweep, markdown tables, and error-against-time plots.

A plot draws each row as a point labelled with its setting (:class:`~station.report.sweeps.common.Plot`
names the column), joins a series' points by a line only where they are a sweep of one ordered
knob, rings the station's default settings, and picks each axis's scale from its values: log
where they span a decade or more, with few enough tick labels that none overlap.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from station.core.plotting import pyplot
from station.report.sweeps.common import Plot, Table

__all__ = ["draw_plot", "markdown_table", "write_csv", "write_plot"]

LOG_SPAN = 10.0
"""An axis whose values span at least this ratio is drawn log."""
MAX_TICKS = 6
"""The most tick labels an axis gets."""
FLOOR = 1e-9
"""Zero errors (an exact path) are drawn at this value on a log axis."""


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
    """``DIR/NAME.png``, the table's plot (:func:`draw_plot`); None when the table wants none."""
    if table.plot is None or not table.rows:
        return None
    figure = draw_plot(table)
    path = folder / f"{table.name}.png"
    figure.savefig(path)
    pyplot().close(figure)
    return path


def draw_plot(table: Table) -> Any:
    """The matplotlib figure of ``table``'s plot: a series per value of its series column, each
    point labelled, lines only through ordered sweeps, the default settings ringed."""
    plot = table.plot
    if plot is None:
        raise ValueError(f"table {table.name} has no plot")
    figure, axes = pyplot().subplots(figsize=(6.4, 4.4), dpi=110)
    xs = [float(row[plot.x]) for row in table.rows]
    ys = [float(row[plot.y]) for row in table.rows]
    log_x, log_y = _is_log(xs), _is_log(ys)

    def point(row: dict) -> tuple[float, float]:
        return _shown(row[plot.x], log_x), _shown(row[plot.y], log_y)

    for name, rows in _series(table.rows, plot).items():
        points = [point(row) for row in rows]
        style = "o-" if plot.ordered and len(rows) > 1 else "o"
        (line,) = axes.plot(*zip(*points, strict=True), style, ms=5, lw=1.2, label=name or None)
        for row, at in zip(rows, points, strict=True):
            axes.annotate(
                _label(row, plot),
                at,
                textcoords="offset points",
                xytext=(4, 4),
                fontsize=7,
                color=line.get_color(),
            )
    chosen = [point(row) for row in table.rows if plot.default and all(row[k] == v for k, v in plot.default)]
    if chosen:
        axes.plot(
            *zip(*chosen, strict=True), "o", ms=13, mfc="none", mec="black", mew=1.5, label="station default"
        )
    _scale(axes, "x", xs, log_x)
    _scale(axes, "y", ys, log_y)
    axes.set_xlabel(plot.x.replace("_", " "))
    axes.set_ylabel(plot.y.replace("_", " "))
    axes.set_title(table.title, fontsize=10)
    axes.grid(True, which="major", alpha=0.3)
    if axes.get_legend_handles_labels()[1]:
        axes.legend(fontsize=7, title=_legend_title(plot), title_fontsize=7)
    figure.tight_layout()
    return figure


def _series(rows: list[dict], plot: Plot) -> dict[str, list[dict]]:
    """The rows by value of the series column, in the table's order (one series without one)."""
    if plot.series is None:
        return {"": rows}
    names = dict.fromkeys(str(row[plot.series]) for row in rows)
    return {name: [row for row in rows if str(row[plot.series]) == name] for name in names}


def _label(row: dict, plot: Plot) -> str:
    """A point's setting, as its label column gives it ('' without one)."""
    if plot.label is None:
        return ""
    value = row[plot.label]
    return f"{value:g}" if isinstance(value, float) else str(value)


def _legend_title(plot: Plot) -> str | None:
    """What the colours are, and what the points' labels are."""
    parts = [plot.series] if plot.series else []
    if plot.label and plot.label != plot.series:
        parts.append(f"points: {plot.label}")
    return ", ".join(parts) or None


def _shown(value: float, log: bool) -> float:
    """Where a value is drawn: zero (an exact path) at :data:`FLOOR` on a log axis."""
    return max(float(value), FLOOR) if log else float(value)


def _is_log(values: list[float]) -> bool:
    """Whether the values (ignoring zeros) span a decade or more."""
    positive = [v for v in values if v > 0]
    return len(positive) > 1 and max(positive) / min(positive) >= LOG_SPAN


def _scale(axes: Any, which: str, values: list[float], log: bool) -> None:
    """Log (labels at 1, 2, 5 × 10^k, or at decades only where the values span more than two),
    else linear; at most :data:`MAX_TICKS` labels, none on minor ticks."""
    from matplotlib import ticker

    axis = axes.xaxis if which == "x" else axes.yaxis
    if not log:
        axis.set_major_locator(ticker.MaxNLocator(nbins=MAX_TICKS - 1))
        return
    (axes.set_xscale if which == "x" else axes.set_yscale)("log")
    positive = [v for v in values if v > 0]
    subs = (1.0, 2.0, 5.0) if max(positive) / min(positive) <= 100 else (1.0,)
    axis.set_major_locator(ticker.LogLocator(base=10, subs=subs, numticks=MAX_TICKS))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(ticker.NullFormatter())
