"""The hull's depth (``station.subject.hull.depth``) against analytic truth: a sphere seen by a
ring of 4, 8 or 16 cameras, its silhouettes rendered exactly.

The hull holds the sphere up to the silhouettes' pixels: a point of the sphere whose image lies
at least √2/2 pixel inside the sphere's outline in every view has a silhouette pixel nearest to
it, so the hull holds the sphere shrunk by 0.75 pixel at the farthest distance from a camera,
and its depth is never behind that sphere's. The checks of the definition itself (the depth is
where the ray enters every cone) project with :meth:`RigCamera.project`, not the module's code.
"""

import numpy as np
import pytest

from station.core.errors import StationError
from station.subject.hull.depth import HullDepthSettings, HullDepthStage, hull_depth_reference
from tests.subject.hull.conftest import RADIUS_M, RING_M, sphere_depth, sphere_scene

BACKENDS = ["numpy", "opencl"]


def _inside(rig, silhouettes, points_m: np.ndarray) -> np.ndarray:
    """The definition, independently: in the box, and in front of every camera with a
    silhouette pixel nearest to the point's image."""
    inside = np.all((points_m >= rig.volume_min_m) & (points_m <= rig.volume_max_m), axis=-1)
    for camera, mask in zip(rig.cameras, silhouettes, strict=True):
        pixel = np.floor(camera.project(points_m) + 0.5).astype(int)
        height, width = mask.shape
        seen = (camera.pose.to_camera(points_m)[..., 2] > 0) & np.all(
            (pixel >= 0) & (pixel < (width, height)), axis=-1
        )
        column, row = np.clip(pixel[..., 0], 0, width - 1), np.clip(pixel[..., 1], 0, height - 1)
        inside &= seen & mask[row, column]
    return inside


def _points(rig, depth_m: np.ndarray, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """World points at z-depth ``depth_m`` (…) on the virtual rays of pixels (rows, columns)."""
    centre, rays = rig.virtual.rays_world()
    rays = rays[rows, columns]
    return centre + (depth_m / (rays @ rig.virtual.pose.rotation[2]))[..., None] * rays


@pytest.mark.parametrize("views", [4, 8, 16])
@pytest.mark.parametrize("backend", BACKENDS)
def test_the_hull_holds_the_sphere_up_to_its_pixels(views, backend):
    scene = sphere_scene(views)
    depth = HullDepthStage(scene.rig, HullDepthSettings(backend))(scene.silhouettes)
    assert depth.dtype == np.float32 and depth.shape == scene.depth_m.shape
    margin_m = 0.75 * (RING_M + RADIUS_M) / 150.0
    shrunk = sphere_depth(scene.rig.virtual, scene.centre_m, RADIUS_M - margin_m)
    held = np.isfinite(shrunk)
    assert held.sum() > 3000
    assert np.all(depth[held] <= shrunk[held] + 1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_more_views_carve_a_tighter_hull(backend):
    excess, spill = [], []
    for views in (4, 8, 16):
        scene = sphere_scene(views)
        depth = HullDepthStage(scene.rig, HullDepthSettings(backend))(scene.silhouettes)
        both = np.isfinite(depth) & np.isfinite(scene.depth_m)
        excess.append(float(np.mean(scene.depth_m[both] - depth[both])))
        spill.append(int(np.sum(np.isfinite(depth) & ~np.isfinite(scene.depth_m))))
    assert excess[0] > excess[1] > excess[2] >= -1e-3, excess
    assert spill[0] > spill[1] > spill[2], spill
    assert excess[2] < 0.1 * excess[0]


def test_the_depth_is_where_the_ray_enters_every_cone():
    """Just past the depth the ray is inside every view's cone; nowhere in the metre before it
    (sampled every 0.3 mm, a fiftieth of a view pixel's footprint) is it."""
    scene = sphere_scene(8)
    rig = scene.rig
    depth = hull_depth_reference(rig, scene.silhouettes)
    rows, columns = np.nonzero(np.isfinite(depth))
    pick = np.random.default_rng(3).choice(len(rows), 300, replace=False)
    rows, columns = rows[pick], columns[pick]
    z = depth[rows, columns]
    assert np.all(_inside(rig, scene.silhouettes, _points(rig, z * (1 + 1e-8), rows, columns)))
    assert not np.any(_inside(rig, scene.silhouettes, _points(rig, z * (1 - 1e-8), rows, columns)))
    before = z[:, None] - np.linspace(1.0, 1e-7, 3000)[None, :]
    points = _points(rig, before, rows[:, None], columns[:, None])
    assert not np.any(_inside(rig, scene.silhouettes, points))


@pytest.mark.parametrize("backend", BACKENDS)
def test_rays_that_miss_the_volume_have_no_depth(backend):
    scene = sphere_scene(8)
    rig = scene.rig
    centre, rays = rig.virtual.rays_world()
    with np.errstate(divide="ignore", invalid="ignore"):
        ends = (np.stack([rig.volume_min_m, rig.volume_max_m]) - centre)[:, None, None, :] / rays
    near = np.nanmax(np.min(ends, axis=0), axis=-1)
    far = np.nanmin(np.max(ends, axis=0), axis=-1)
    missed = near > far
    assert missed.mean() > 0.1
    depth = HullDepthStage(rig, HullDepthSettings(backend))(scene.silhouettes)
    assert np.all(np.isnan(depth[missed]))
    assert np.isfinite(depth).sum() > 3000


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_hull_cut_by_the_volume_starts_on_its_face(backend):
    """A box of half size 0.15 m lies inside the 0.3 m sphere, so the rays through its middle
    are inside every cone from where they enter it: the depth is the box's."""
    scene = sphere_scene(8, box_m=0.15)
    rig = scene.rig
    depth = HullDepthStage(rig, HullDepthSettings(backend))(scene.silhouettes)
    centre, rays = rig.virtual.rays_world()
    middle = tuple(np.array(depth.shape) // 2)
    ray = rays[middle]
    with np.errstate(divide="ignore"):
        ends = (np.stack([rig.volume_min_m, rig.volume_max_m]) - centre) / ray
    entry = centre + np.max(np.min(ends, axis=0)) * ray
    assert depth[middle] == pytest.approx(rig.virtual.pose.to_camera(entry)[2], abs=1e-5)
    assert np.isfinite(depth).sum() < np.isfinite(sphere_scene(8).depth_m).sum()


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_empty_view_leaves_no_hull(backend):
    scene = sphere_scene(4)
    silhouettes = list(scene.silhouettes)
    silhouettes[2] = np.zeros_like(silhouettes[2])
    depth = HullDepthStage(scene.rig, HullDepthSettings(backend))(silhouettes)
    assert depth.shape == scene.depth_m.shape and np.all(np.isnan(depth))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_person_beside_one_view_is_outside_the_hull(backend):
    """A sphere only partly in some views' images: what those views do not see is not hull."""
    scene = sphere_scene(8, focal_px=400.0, centre_m=(0.2, 0.05, 0.0))
    cut = [
        not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
        for mask in scene.silhouettes
    ]
    assert not all(cut)
    depth = HullDepthStage(scene.rig, HullDepthSettings(backend))(scene.silhouettes)
    rows, columns = np.nonzero(np.isfinite(depth))
    points = _points(scene.rig, depth[rows, columns] * (1 + 1e-6), rows, columns)
    assert len(rows) > 1000 and np.all(_inside(scene.rig, scene.silhouettes, points))


def test_silhouettes_empty_in_every_view_are_refused():
    scene = sphere_scene(4)
    empty = [np.zeros_like(mask) for mask in scene.silhouettes]
    with pytest.raises(StationError, match="empty in every view"):
        HullDepthStage(scene.rig, HullDepthSettings("numpy"))(empty)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_wrong_number_of_silhouettes_names_the_missing_camera(backend):
    scene = sphere_scene(4)
    stage = HullDepthStage(scene.rig, HullDepthSettings(backend))
    with pytest.raises(StationError, match=r"4 cameras but 3 silhouettes came \(none for camera 'cam03'\)"):
        stage(scene.silhouettes[:3])
    with pytest.raises(StationError, match="4 cameras but 5 silhouettes"):
        stage([*scene.silhouettes, scene.silhouettes[0]])


def test_a_silhouette_of_the_wrong_size_or_kind_names_its_camera():
    scene = sphere_scene(4)
    stage = HullDepthStage(scene.rig, HullDepthSettings("numpy"))
    wrong = list(scene.silhouettes)
    wrong[1] = wrong[1][:100]
    with pytest.raises(StationError, match=r"camera 'cam01' is 160×100, not the camera's 160×120"):
        stage(wrong)
    wrong[1] = scene.silhouettes[1].astype(np.uint8) * 255
    with pytest.raises(StationError, match="camera 'cam01' must be a bool mask, not uint8"):
        stage(wrong)


def test_an_unknown_backend_is_refused():
    with pytest.raises(StationError, match="unknown hull depth backend 'cuda'"):
        HullDepthSettings("cuda")
