"""What every sweep shares: the table it fills, the budget it may spend, the OpenCL relight
timing at the loop's size, and the error of a light set against the scene's reference.

A sweep is a generator of rows declared with :func:`sweep`, which gives it its table's
name, title and plot; its docstring, which says what it measures, is the table's note. A
sweep that cannot measure some or all of its rows here (the quick report, data that is not on
this machine) raises :class:`NotMeasuredError` with the reason, which the report prints beside the
rows it did measure instead of dropping them silently.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from station.core.lightset import LightSet
from station.core.material import Material
from station.core.products import SpecularMap
from station.core.timing import median_ms
from station.drivers.fake_subject import FakeSubject
from station.report.accuracy import nrmse
from station.report.scene import TERMS, Pixels, Scene
from station.subject.normals import NormalsSettings, NormalsStage
from station.subject.phong_opencl import OpenClPhong

__all__ = [
    "PLASTIC",
    "Budget",
    "NotMeasuredError",
    "Plot",
    "RelightTiming",
    "Rows",
    "Sweep",
    "Table",
    "absent",
    "errors",
    "sweep",
]

Rows = Iterator[dict]
PLASTIC = Material()
"""The loop's default material (k_s = 0.05, n = 20): the sweeps' material unless one says otherwise."""


@dataclass(frozen=True)
class Plot:
    """How a table is drawn: ``y`` (an error) against ``x`` (a time), each point labelled with
    its setting (the ``label`` column), the points of one value of ``series`` in one colour.

    ``ordered``: each series is a sweep of one ordered knob (a count, a size, a threshold), in
    the table's order, so its points are joined by a line; points of different methods never
    are. ``default``: (column, value) pairs that pick the rows of the station's own settings,
    which the plot marks."""

    x: str
    y: str
    series: str | None = None
    label: str | None = None
    ordered: bool = False
    default: tuple[tuple[str, object], ...] = ()


@dataclass
class Table:
    """One sweep's rows (dicts of the same keys), what it measured, and the plot it wants."""

    name: str
    title: str
    note: str
    rows: list[dict] = field(default_factory=list)
    plot: Plot | None = None
    left_out: str | None = None
    """Why some or all rows were not measured in this run, as a sentence; None when none were."""


@dataclass(frozen=True)
class Budget:
    """How much a sweep may measure: the quick report for CI, the full one here."""

    quick: bool
    repeats: int

    @property
    def counts(self) -> tuple[int, ...]:
        return (16, 64) if self.quick else (16, 32, 64, 128, 256)


class RelightTiming:
    """The OpenCL relight time of a light set at the loop's 512² (kernel call, median of repeats),
    on the fake subject at that size (``frame``, its ``pixels``), which every timed sweep shares."""

    def __init__(self, budget: Budget) -> None:
        frame = self.frame = FakeSubject(motion=False).read()
        normals = NormalsStage(NormalsSettings("four", backend="numpy"))(frame)
        self.pixels = Pixels.of(frame, normals.normals, normals.valid)
        self.budget = budget
        self._kernels: dict[tuple, OpenClPhong] = {}

    def relight_ms(
        self,
        lights: LightSet,
        material: Material,
        specular: str = "lights",
        diffuse: str = "lights",
        specular_map: SpecularMap | None = None,
    ) -> float:
        key = (material, specular, diffuse, 0 if specular_map is None else specular_map.radiance.shape[0])
        if key not in self._kernels:
            self._kernels[key] = OpenClPhong(material, diffuse=diffuse, specular=specular, map_height=key[3])
        kernel, p = self._kernels[key], self.pixels
        return median_ms(
            lambda: kernel(p.normals, p.views, p.albedo, lights, np.eye(3), specular_map), self.budget.repeats
        )


class NotMeasuredError(Exception):
    """Raised by a sweep, after the rows it could measure, when it cannot measure the rest here
    (not a failure: the report prints the message, one sentence saying why, in the section)."""


def absent(what: str, path: Path) -> str:
    """Why rows that need real data were not measured: what they need and where it was looked
    for. The data (``../shared/data``) sits beside a source checkout; a wheel has none."""
    return (
        f"{what} {'are' if what.endswith('s') else 'is'} not on this machine ({path} is absent; "
        "the real data sits in ../shared/data beside a source checkout, and an installed wheel has none)."
    )


def errors(scene: Scene, lights: LightSet, material: Material, **paths: object) -> dict[str, float]:
    """nRMSE per term; a term the material leaves out (a zero reference) is not reported."""
    estimate, truth = scene.render(lights, material, **paths), scene.reference(material)
    return {f"error_{term}": nrmse(estimate[term], truth[term]) for term in TERMS if np.any(truth[term])}


@dataclass(frozen=True)
class Sweep:
    """One sweep: its table's name, title, note and plot, and the generator of its rows."""

    name: str
    title: str
    note: str
    plot: Plot | None
    rows: Callable[[Scene, RelightTiming, Budget], Rows]

    def __call__(self, scene: Scene, timing: RelightTiming, budget: Budget) -> Table:
        table = Table(self.name, self.title, self.note, plot=self.plot)
        try:
            for row in self.rows(scene, timing, budget):
                table.rows.append(row)
        except NotMeasuredError as reason:
            table.left_out = str(reason)
        return table


def sweep(
    name: str, title: str, plot: Plot | None = None
) -> Callable[[Callable[[Scene, RelightTiming, Budget], Rows]], Sweep]:
    """Declare a generator of rows, its docstring saying what it measures, as the sweep of table ``name``."""

    def declare(rows: Callable[[Scene, RelightTiming, Budget], Rows]) -> Sweep:
        return Sweep(name, title, " ".join((rows.__doc__ or "").split()), plot, rows)

    return declare
