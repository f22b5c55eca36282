"""The report's sweeps: for every approximation knob, its error against a high-accuracy
reference and its run time (the median of repeats, on the OpenCL device the run selected).

Each sweep returns a :class:`~station.report.sweeps.common.Table`. Errors are nRMSE
(:func:`station.report.accuracy.nrmse`) on the relit image against the all-texel float64
render of :class:`~station.report.scene.Scene`, unless a table says otherwise; times are
measured at the loop's size (512², 360×180 maps for the loop's own stages).
"""

from station.report.sweeps.chain import DEFAULT_PRESET, PRESETS, fixture_sweep, presets_sweep
from station.report.sweeps.common import Budget, RelightTiming, Sweep, Table
from station.report.sweeps.dynamics import dynamics_sweep
from station.report.sweeps.hdr import memorial_sweep, merge_sweep
from station.report.sweeps.lighting import (
    culling_sweep,
    lights_sweep,
    real_probes_sweep,
    sh9_sweep,
    specular_sweep,
)
from station.report.sweeps.subject import normals_sweep, precision_sweep

__all__ = ["DEFAULT_PRESET", "PRESETS", "SWEEPS", "Budget", "RelightTiming", "Sweep", "Table"]

SWEEPS: dict[str, Sweep] = {
    s.name: s
    for s in (
        lights_sweep,
        specular_sweep,
        sh9_sweep,
        culling_sweep,
        normals_sweep,
        precision_sweep,
        merge_sweep,
        memorial_sweep,
        real_probes_sweep,
        presets_sweep,
        fixture_sweep,
        dynamics_sweep,
    )
}
"""Every sweep, in the order of the report."""
