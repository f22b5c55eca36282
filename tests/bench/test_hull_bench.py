"""station bench hull on a small rig: its rows hold the figures the issue asks for, in range."""

from __future__ import annotations

from station.bench import hull
from station.core.console import progress


def test_the_accuracy_and_time_rows_are_measured_against_the_truth():
    lights = hull._sky_lights()
    with progress(3, "hull") as bar:
        exact = hull._accuracy(8, "true silhouettes", 128, lights, bar)
        plate = hull._accuracy(8, "plate", 128, lights, bar)
        times = hull._times(4, 128, 1, bar)
    views, case, iou, mean_mm, p95_mm, signed_mm, missed, excess, *angles, shading = exact
    assert (views, case, iou) == (8, "true silhouettes", "1.000")
    assert 0 < float(mean_mm) <= float(p95_mm) < 60 and float(signed_mm) < 0  # the hull lies in front
    assert float(missed.rstrip("%")) < 1 and float(excess.rstrip("%")) > 0
    assert all(0 < float(angle) < 45 for angle in angles) and float(shading.rstrip("%")) < 50
    assert float(plate[2]) > 0.95
    assert times[0] == 4 and all(float(cell) > 0 for cell in times[1:7])
    assert float(times[7]) < 1e-4 and times[8] <= 10  # the kernel keeps to the float64 walk
