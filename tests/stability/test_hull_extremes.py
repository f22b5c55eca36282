"""The visual hull on degenerate rigs and silhouettes: a view filled by the user, a virtual camera
standing where a real one stands (its rays project to points there), one-pixel silhouettes and
silhouettes cut by the image border. Depth stays finite or NaN, never inf or negative, and the
kernel keeps to the float64 walk."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from station.drivers.fake_rig import FakeRig
from station.subject.hull.depth import HullDepthSettings, HullDepthStage, hull_depth_reference

pytestmark = pytest.mark.stability

SMALL = {"width": 96, "height": 72, "virtual_size": 64, "motion": False, "views": 4}


def _both(rig, silhouettes) -> tuple[np.ndarray, np.ndarray]:
    kernel = HullDepthStage(rig, HullDepthSettings(backend="opencl"))(silhouettes)
    return kernel, hull_depth_reference(rig, silhouettes)


def _sane(kernel: np.ndarray, reference: np.ndarray) -> None:
    for depth in (kernel, reference):
        assert not np.isinf(depth).any() and not (depth <= 0).any()
    both = np.isfinite(kernel) & np.isfinite(reference)
    assert (np.isfinite(kernel) != np.isfinite(reference)).sum() <= max(2, both.sum() // 100)
    np.testing.assert_allclose(kernel[both], reference[both], rtol=1e-4)


def test_a_view_filled_by_the_user_constrains_nothing():
    fake = FakeRig(**SMALL)
    fake.read()
    silhouettes = list(fake.truth.silhouettes)
    silhouettes[1] = np.ones_like(silhouettes[1])
    kernel, reference = _both(fake.rig, silhouettes)
    _sane(kernel, reference)
    loose = HullDepthStage(fake.rig)(fake.truth.silhouettes)
    assert np.isfinite(kernel).sum() >= np.isfinite(loose).sum()  # one view fewer carves less


def test_a_virtual_camera_where_a_real_camera_stands():
    fake = FakeRig(**SMALL)
    fake.read()
    camera = fake.rig.cameras[0]
    k = fake.rig.virtual.intrinsics
    virtual = dataclasses.replace(fake.rig.virtual, pose=camera.pose)
    rig = dataclasses.replace(fake.rig, virtual=virtual)
    kernel, reference = _both(rig, fake.truth.silhouettes)
    _sane(kernel, reference)
    assert np.isfinite(kernel).any() and k.width == 64


@pytest.mark.parametrize("where", ["centre", "corner"])
def test_one_pixel_and_border_cut_silhouettes(where):
    fake = FakeRig(**SMALL)
    fake.read()
    silhouettes = []
    for silhouette in fake.truth.silhouettes:
        tiny = np.zeros_like(silhouette)
        rows, cols = np.nonzero(silhouette)
        if where == "centre":
            tiny[int(np.median(rows)), int(np.median(cols))] = True
        else:
            tiny[: rows.min() + 10, : cols.min() + 10] = silhouette[: rows.min() + 10, : cols.min() + 10]
            tiny[0, :] = True
        silhouettes.append(tiny)
    _sane(*_both(fake.rig, silhouettes))
