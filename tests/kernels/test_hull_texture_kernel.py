"""``kernels/hull_texture.cl`` on the OpenCL platform in use (PoCL here) against the numpy stage
(the same z-buffer visibility, float32) and the float64 reference of
:mod:`station.subject.hull.texture`.

Stated tolerance: against the numpy stage, colours within 1e-4 at all but 0.1% of the points
and within 0.05 everywhere (the rest are points at one of the visibility tests' thresholds,
where float32 rounding decides either way), and the same count of points no view sees, to
0.1%. Measured (this machine): the fake rig's body at 96² within 4e-6 everywhere; at 512² and
its hull's depth, 4 of 81,612 points over 1e-4, the largest 0.012; 0.7% of the points differ
from the reference by over 0.02 (its segment visibility), as the numpy stage's do.
"""

import dataclasses

import numpy as np
import pytest

from station.core.colour import srgb_to_linear
from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.rig import Rig
from station.drivers.fake_rig import FakeRig
from station.subject.hull.silhouettes import Views
from station.subject.hull.texture import HullTextureStage, TextureSettings, hull_texture_reference
from tests.subject.hull.conftest import RADIUS_M, sphere_hits, sphere_scene

BACKGROUND = np.array([0.05, 0.02, 0.02])


def _views(rig: Rig) -> Views:
    """The sphere's silhouettes and colours (a function of the surface point) in every view."""
    silhouettes, colours = [], []
    for camera in rig.cameras:
        origin, rays = camera.rays_world()
        distance = sphere_hits(camera, np.zeros(3), RADIUS_M)
        points = origin + rays * np.nan_to_num(distance)[..., None]
        paint = 0.5 + 0.4 * np.sin(
            np.stack([9 * points[..., 0], 11 * points[..., 1], 7 * points[..., 2]], -1)
        )
        hit = np.isfinite(distance)
        silhouettes.append(hit)
        colours.append(np.where(hit[..., None], paint, BACKGROUND).astype(np.float32))
    return Views(tuple(silhouettes), tuple(colours))


def _compare(
    rig: Rig, views: Views, depth_m: np.ndarray, blend: int = TextureSettings.views, lanes: int | None = None
) -> np.ndarray:
    """The kernel's texture, after checking it against the numpy stage's."""
    kernel = HullTextureStage(rig, TextureSettings(views=blend, backend="opencl"), lanes=lanes)
    numpy = HullTextureStage(rig, TextureSettings(views=blend, backend="numpy"))
    texture, expected = kernel(views, depth_m), numpy(views, depth_m)
    present = np.isfinite(depth_m)
    assert texture.dtype == np.float32
    assert np.all(texture[~present] == 0)
    difference = np.abs(texture - expected).max(axis=-1)[present]
    assert np.mean(difference > 1e-4) <= 1e-3
    assert difference.max(initial=0.0) <= 0.05
    assert abs(kernel.unseen_px - numpy.unseen_px) <= max(1, 1e-3 * np.count_nonzero(present))
    return texture


@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noisy"])
def test_kernel_matches_the_numpy_stage_and_the_reference_on_the_fake_rig(noise):
    rig = FakeRig(views=8, width=160, height=120, virtual_size=96, motion=False, noise=noise)
    capture = rig.read()
    colours = tuple(srgb_to_linear(image / 255.0).astype(np.float32) for image in capture.images)
    views = Views(rig.truth.silhouettes, colours)
    depth = rig.truth.depth_m.astype(np.float32)
    texture = _compare(rig.rig, views, depth)
    reference = hull_texture_reference(rig.rig, views, depth)
    differs = np.abs(texture - reference).max(axis=-1) > 0.02
    assert np.count_nonzero(differs) <= 0.02 * np.count_nonzero(np.isfinite(depth))


@pytest.mark.parametrize("views", [4, 16])
@pytest.mark.parametrize("blend", [1, 3, 16])
def test_kernel_matches_the_numpy_stage_for_any_rig_and_blend(views, blend):
    """4 to 16 (MAX_VIEWS) cameras, one view blended up to all of them (the penalty past the
    last is then π)."""
    scene = sphere_scene(views, virtual_px=40, virtual_focal_px=90.0)
    _compare(scene.rig, _views(scene.rig), scene.depth_m.astype(np.float32), blend)


@pytest.mark.parametrize("lanes", [8, 16])
def test_kernel_takes_cameras_of_different_sizes_and_any_point_count(lanes):
    """Each view's image, silhouette and z-buffer have their own size (odd, and not a multiple of
    the lanes), and the points are not a multiple of the lanes either: one, then 37. 16 lanes
    take the hardware gathers on AVX-512, 8 the loops of loads."""
    scene = sphere_scene(6, virtual_px=48, virtual_focal_px=110.0)
    depth = scene.depth_m.astype(np.float32)
    cameras = list(scene.rig.cameras)
    for k, (width, height) in ((1, (101, 77)), (4, (203, 151))):
        lens = cameras[k].intrinsics
        scale = width / lens.width
        cameras[k] = dataclasses.replace(
            cameras[k],
            intrinsics=Intrinsics(
                lens.fx * scale, lens.fy * scale, (width - 1) / 2, (height - 1) / 2, width, height
            ),
        )
    rig = dataclasses.replace(scene.rig, cameras=tuple(cameras))
    views = _views(rig)
    _compare(rig, views, depth, lanes=lanes)
    present = np.flatnonzero(np.isfinite(depth))
    for count in (1, 37):
        kept = present[:: len(present) // count][:count]
        some = np.full(depth.shape, np.nan, np.float32)
        some.ravel()[kept] = depth.ravel()[kept]
        _compare(rig, views, some, lanes=lanes)


def test_kernel_refuses_more_views_than_it_takes():
    rig = sphere_scene(17, virtual_px=16).rig
    with pytest.raises(StationError, match="at most 16 cameras, not 17"):
        HullTextureStage(rig, TextureSettings(backend="opencl"))
