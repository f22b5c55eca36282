"""``kernels/hull.cl`` on the OpenCL platform in use (PoCL here) against the float64 reference
walk of :func:`station.subject.hull.depth.hull_depth_reference`.

Stated tolerance: on at least 99.9 % of the pixels with depth in both, |Δz| ≤ 3 × 10⁻⁵ · z
(under 3 % of a pixel's footprint z / fx for fx up to 1000 px), and the masks differ on at most
0.1 % of the pixels. Both walk each ray exactly from pixel boundary to pixel boundary; they
differ in float32 against float64 and in where they test past a boundary: the kernel
:data:`~station.kernels.hull.PROBE` (4 × 10⁻⁶ of the depth) past it, the reference 10⁻⁹, and
where a view sees the ray move slowly, float32 may take a few probes to leave a boundary. So
the kernel's depth is a few probe widths behind at most, and a piece of hull thinner than that
along a ray (a sliver at a step of the pixelated silhouettes) may be missed or, by rounding,
found where a float64 walk with the kernel's probe misses it. With that probe the reference
agrees everywhere but on such slivers. Measured: on the spheres here, every pixel within
2.5 × 10⁻⁶ · z and no mask difference; at 512² with 640 × 480 views (the fake rig, a body of
ellipsoids), 0–10 of ~100k pixels off and 0–2 mask pixels.
"""

import numpy as np
import pytest

from station.kernels.hull import PROBE
from station.subject.hull.depth import (
    HullDepthSettings,
    HullDepthStage,
    depth_kernel,
    hull_depth_reference,
    outside_distance_px,
)
from tests.subject.hull.conftest import sphere_scene

RELATIVE = 3e-5


def _kernel_depth(scene, lanes: int | None = None) -> np.ndarray:
    kernel = depth_kernel(scene.rig, lanes=lanes)
    fields = [outside_distance_px(mask) for mask in scene.silhouettes]
    return kernel([field for field, _ in fields], [origin for _, origin in fields])


def _agree(kernel: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """The share of the pixels whose masks differ, and that of the pixels with depth in both
    that are off by more than 3 × 10⁻⁵ · z."""
    found, expected = np.isfinite(kernel), np.isfinite(reference)
    both = found & expected
    off = np.abs(kernel[both] - reference[both]) > RELATIVE * reference[both]
    return float(np.mean(found != expected)), float(np.mean(off))


@pytest.mark.parametrize("views", [4, 8, 16])
def test_kernel_matches_the_reference_walk(views):
    scene = sphere_scene(views)
    kernel = HullDepthStage(scene.rig, HullDepthSettings("opencl"))(scene.silhouettes)
    assert kernel.dtype == np.float32
    masks, off = _agree(kernel, hull_depth_reference(scene.rig, scene.silhouettes))
    assert masks <= 1e-3 and off <= 1e-3
    masks, off = _agree(kernel, hull_depth_reference(scene.rig, scene.silhouettes, probe=PROBE))
    assert masks * kernel.size <= 2 and off * np.isfinite(kernel).sum() <= 2  # slivers only


@pytest.mark.parametrize("lanes", [8, 16])
def test_both_lane_widths_and_odd_sizes_match_the_reference(lanes):
    """16 lanes take the hardware gather on AVX-512, 8 the loop of loads; a 37 × 23 virtual
    image and 101 × 77 views fill no tile, row or group evenly, and the sphere leaves the views'
    images."""
    scene = sphere_scene(
        8,
        size=(101, 77),
        virtual_px=(37, 23),
        focal_px=250.0,
        virtual_focal_px=80.0,
        centre_m=(0.2, 0.05, 0.0),
    )
    assert any(mask[:, -1].any() or mask[0].any() for mask in scene.silhouettes)
    kernel = _kernel_depth(scene, lanes)
    assert kernel.shape == (23, 37) and np.isfinite(kernel).sum() > 100
    masks, off = _agree(kernel, hull_depth_reference(scene.rig, scene.silhouettes, probe=PROBE))
    assert masks * kernel.size <= 1 and off * np.isfinite(kernel).sum() <= 1


def test_the_kernel_reads_the_same_fields_as_their_definition():
    """The distance fields: chessboard distances to the nearest silhouette pixel on its
    bounding box, 0 on it, saturated at 255, so a step of D − 1 pixels is safe."""
    mask = np.zeros((300, 400), bool)
    mask[10, 20] = mask[290, 390] = True
    field, (x, y) = outside_distance_px(mask)
    assert (x, y) == (20, 10) and field.shape == (281, 371) and field.dtype == np.uint8
    rows, columns = np.mgrid[10:291, 20:391]
    chessboard = np.minimum(
        np.maximum(abs(rows - 10), abs(columns - 20)), np.maximum(abs(rows - 290), abs(columns - 390))
    )
    np.testing.assert_array_equal(field, np.minimum(chessboard, 255))
    with pytest.raises(ValueError, match="empty silhouette"):
        outside_distance_px(np.zeros((4, 4), bool))
