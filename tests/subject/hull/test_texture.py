"""The hull's texture against analytic scenes: a sphere painted with a colour that is a function
of the surface point, ray cast into every view over a plain background, textured at its TRUE
depth; a small sphere hiding part of the big one from one camera; a virtual camera standing
exactly at a real one. ``zbuffer`` runs on both backends (the numpy stage and the OpenCL kernel),
``segment`` is the float64 reference.

Measured (this machine), largest channel error over the sphere points that some camera sees
within 72° of their normal (1925 of 1976): segment median 0.0017, p99 0.015, max 0.035; zbuffer
0.0017, 0.017, 0.044 (both backends alike, here and below). Red leaking onto the 382 points the
small sphere hides from cam00: p99 under 1e-4 for both (max 0.096 for segment, at the shadow's
edge), against ~0.2 if cam00 were blended. Virtual camera at cam02: zbuffer gives its pixels
everywhere (to 1e-5), segment on 98.5% of them (0.0023 at most elsewhere). Pixels where the two
visibilities differ by over 0.02: 1.9% (two spheres), 0.7% (the fake rig's body).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from station.core.colour import srgb_to_linear
from station.core.errors import StationError
from station.core.frames import Intrinsics
from station.core.registry import BACKENDS
from station.core.rig import Rig, RigCamera
from station.subject.hull.silhouettes import Views
from station.subject.hull.texture import (
    HullTextureStage,
    TextureSettings,
    hull_texture_reference,
)
from tests.subject.hull.conftest import RADIUS_M, RING_M, look_at, sphere_hits, sphere_scene

BACKGROUND = np.array([0.02, 0.02, 0.02])
SMALL_RADIUS_M = 0.08
SMALL_CENTRE_M = np.array([0.0, 0.0, -0.55])
"""Between the big sphere and cam00, which stands at (0, 0, −RING_M)."""


def _paint(points_m: np.ndarray) -> np.ndarray:
    """The big sphere's colour at world points (..., 3): smooth stripes across it (a function of
    the point alone, so every view sees the same colour there), red kept low so that the small
    red sphere shows if it leaks in."""
    x, y, z = points_m[..., 0], points_m[..., 1], points_m[..., 2]
    return np.stack(
        [
            0.05 + 0.03 * np.sin(9 * y),
            0.5 + 0.35 * np.sin(14 * x + 6 * y),
            0.5 + 0.35 * np.cos(12 * z - 7 * y),
        ],
        axis=-1,
    )


SMALL_COLOUR = np.array([0.9, 0.1, 0.1])
TEXTURES = [("segment", "numpy"), ("zbuffer", "numpy"), ("zbuffer", "opencl")]
"""(visibility, backend): ``segment`` is the float64 reference, ``zbuffer`` the stage."""


def _texture(rig: Rig, views: Views, depth: np.ndarray, visibility: str, backend: str) -> np.ndarray:
    """The reference's texture for ``segment``, else the stage's on ``backend``."""
    settings = TextureSettings(visibility=visibility, backend=backend)
    if visibility == "segment":
        return hull_texture_reference(rig, views, depth, settings)
    texture = HullTextureStage(rig, settings)(views, depth)
    assert texture.dtype == np.float32
    return texture


def _render(camera: RigCamera, small: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's silhouette, linear RGB (float32) and the distance of its hits, NaN for none."""
    origin, rays = camera.rays_world()
    big = sphere_hits(camera, np.zeros(3), RADIUS_M)
    near = sphere_hits(camera, SMALL_CENTRE_M, SMALL_RADIUS_M) if small else np.full_like(big, np.nan)
    on_small = np.isfinite(near) & ~(big < near)
    distance = np.where(on_small, near, big)
    points = origin + rays * np.nan_to_num(distance)[..., None]
    colour = np.where(on_small[..., None], SMALL_COLOUR, _paint(points))
    hit = np.isfinite(distance)
    colour = np.where(hit[..., None], colour, BACKGROUND).astype(np.float32)
    return hit, colour, distance


def _views(rig: Rig, small: bool = False) -> Views:
    rendered = [_render(camera, small) for camera in rig.cameras]
    return Views(tuple(r[0] for r in rendered), tuple(r[1] for r in rendered))


def _truth(rig: Rig, small: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The virtual camera's true z-depth (NaN off the spheres), colour, and world points."""
    _, colour, distance = _render(rig.virtual, small)
    origin, rays = rig.virtual.rays_world()
    depth = distance * (rays @ rig.virtual.pose.rotation[2])
    return depth, colour.astype(np.float64), origin + rays * distance[..., None]


def _sphere_rig(virtual_px: int = 96) -> Rig:
    return sphere_scene(8, virtual_px=virtual_px, virtual_focal_px=2.2 * virtual_px).rig


def _errors(texture: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.abs(texture - truth)[mask].max(axis=-1)


def _well_seen(rig: Rig, points_m: np.ndarray, cosine: float = 0.3) -> np.ndarray:
    """Where some camera sees the big sphere's surface within acos(``cosine``) of its normal (72°):
    near the poles the ring sees it only edge-on, at its silhouettes' rims, and nothing can."""
    normals = points_m / RADIUS_M
    best = np.full(points_m.shape[:-1], -np.inf)
    for camera in rig.cameras:
        towards = camera.pose.centre_m - points_m
        best = np.fmax(best, np.sum(normals * towards, axis=-1) / np.linalg.norm(towards, axis=-1))
    return best >= cosine


@pytest.mark.parametrize(("visibility", "backend"), TEXTURES)
def test_texture_at_the_true_depth_is_the_spheres_colour(visibility, backend):
    rig = _sphere_rig()
    depth, truth, points = _truth(rig)
    texture = _texture(rig, _views(rig), depth, visibility, backend)
    present = np.isfinite(depth)
    errors = _errors(texture, truth, present & _well_seen(rig, points))
    assert np.median(errors) <= 0.005
    assert np.percentile(errors, 99) <= 0.03
    assert errors.max() <= 0.06
    assert np.all(texture[~present] == 0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_zbuffer_agrees_with_the_segment_reference(backend):
    rig = _occlusion_rig(96)
    depth, _, _ = _truth(rig, small=True)
    views = _views(rig, small=True)
    fast = HullTextureStage(rig, TextureSettings(backend=backend))(views, depth)
    reference = hull_texture_reference(rig, views, depth)
    differs = np.abs(fast - reference).max(axis=-1) > 0.02
    assert np.count_nonzero(differs) <= 0.03 * np.count_nonzero(np.isfinite(depth))


def _occlusion_rig(virtual_px: int = 128) -> Rig:
    """The sphere rig with the virtual camera 30° round from cam00 towards cam01, so that cam00
    is the second nearest of the three views blended (about a quarter of the weight), and a
    volume that holds the small sphere too."""
    rig = _sphere_rig(virtual_px)
    angle = np.radians(30.0)
    position = RING_M * np.array([np.sin(angle), 0.0, -np.cos(angle)])
    virtual = dataclasses.replace(rig.virtual, pose=look_at(position, np.zeros(3)))
    return dataclasses.replace(
        rig, virtual=virtual, volume_min_m=np.full(3, -0.7), volume_max_m=np.full(3, 0.7)
    )


@pytest.mark.parametrize(("visibility", "backend"), TEXTURES)
def test_a_camera_that_the_small_sphere_blocks_is_not_used(visibility, backend):
    rig = _occlusion_rig()
    depth, truth, points = _truth(rig, small=True)
    camera = rig.cameras[0]
    # Big-sphere points whose segment to cam00 passes through the small sphere.
    to_camera = camera.pose.centre_m - points
    to_camera /= np.linalg.norm(to_camera, axis=-1, keepdims=True)
    offset = SMALL_CENTRE_M - points
    along = np.sum(offset * to_camera, axis=-1)
    miss = np.linalg.norm(offset - along[..., None] * to_camera, axis=-1)
    on_big = np.isfinite(depth) & (np.linalg.norm(points, axis=-1) > RADIUS_M - 1e-6)
    hidden = on_big & (along > 0) & (miss < SMALL_RADIUS_M)
    assert np.count_nonzero(hidden) >= 100  # the scene does what it says
    texture = _texture(rig, _views(rig, small=True), depth, visibility, backend)
    red_leak = texture[hidden, 0] - truth[hidden, 0]
    assert np.percentile(red_leak, 99) <= 0.05  # cam00 alone would bring ~0.2 of red
    assert np.median(_errors(texture, truth, hidden)) <= 0.01


@pytest.mark.parametrize(
    ("visibility", "backend", "exact"),
    [(*texture, 0.98 if texture[0] == "segment" else 1.0) for texture in TEXTURES],
)
def test_a_virtual_camera_at_a_real_camera_gives_its_pixels(visibility, backend, exact):
    """Every weight goes to the camera the virtual one stands at. Only ``segment`` at the rim:
    the hull stands out of the true sphere, so the true rim's segment to the camera grazes it."""
    sphere = _sphere_rig()
    camera = sphere.cameras[2]
    rig = dataclasses.replace(sphere, virtual=dataclasses.replace(camera, name="virtual"))
    depth, _, _ = _truth(rig)
    views = _views(rig)
    texture = _texture(rig, views, depth, visibility, backend)
    present = np.isfinite(depth)
    difference = np.abs(texture[present] - views.colours[2][present]).max(axis=-1)
    assert np.mean(difference <= 1e-5) >= exact
    assert difference.max() <= 0.01


@pytest.mark.parametrize("backend", BACKENDS)
def test_points_no_view_sees_take_the_nearest_view_and_are_counted(backend):
    sphere = _sphere_rig()
    rig = dataclasses.replace(sphere, virtual=dataclasses.replace(sphere.cameras[5], name="virtual"))
    depth, _, _ = _truth(rig)
    views = _views(rig)
    blind = Views(tuple(np.zeros_like(s) for s in views.silhouettes), views.colours)
    stage = HullTextureStage(rig, TextureSettings(backend=backend))
    texture = stage(blind, depth)
    present = np.isfinite(depth)
    assert stage.unseen_px == np.count_nonzero(present)
    np.testing.assert_allclose(texture[present], views.colours[5][present], atol=1e-5)
    stage(views, depth)
    assert stage.unseen_px <= 0.01 * np.count_nonzero(present)  # the rim, edge-on to every view


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_depth_gives_a_black_texture(backend):
    rig = _sphere_rig(32)
    lens: Intrinsics = rig.virtual.intrinsics
    stage = HullTextureStage(rig, TextureSettings(backend=backend))
    texture = stage(_views(rig), np.full((lens.height, lens.width), np.nan, np.float32))
    assert texture.shape == (lens.height, lens.width, 3) and not texture.any()
    assert stage.unseen_px == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_input_is_one_sentence(backend):
    rig = _sphere_rig(32)
    views = _views(rig)
    stage = HullTextureStage(rig, TextureSettings(backend=backend))
    depth = np.full((32, 32), 2.5, np.float32)
    with pytest.raises(StationError, match="depth is 16×32, not the virtual camera's 32×32"):
        stage(views, depth[:, :16])
    with pytest.raises(StationError, match="8 cameras but 7 views"):
        stage(Views(views.silhouettes[:7], views.colours[:7]), depth)
    with pytest.raises(StationError, match="positive and finite"):
        stage(views, np.where(np.eye(32, dtype=bool), -1.0, depth))
    with pytest.raises(StationError, match="camera 'cam03': its view is 80×60"):
        small = list(views.colours)
        small[3] = small[3][::2, ::2]
        stage(Views(views.silhouettes, tuple(small)), depth)
    with pytest.raises(StationError, match="unknown texture visibility 'raytrace'"):
        TextureSettings(visibility="raytrace")
    with pytest.raises(StationError, match="views=0"):
        TextureSettings(views=0)
    with pytest.raises(StationError, match="unknown texture backend 'cuda'"):
        TextureSettings(backend="cuda")
    with pytest.raises(StationError, match="opencl texture judges visibility by z-buffer only"):
        HullTextureStage(rig, TextureSettings(visibility="segment", backend="opencl"))


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_zbuffer_agrees_with_the_segment_reference_on_the_fake_rig(backend):
    fake_rig = pytest.importorskip("station.drivers.fake_rig", reason="drivers/fake_rig.py is not there yet")
    rig = fake_rig.FakeRig(views=8, width=160, height=120, virtual_size=96, motion=False)
    capture = rig.read()
    colours = tuple(srgb_to_linear(image / 255.0).astype(np.float32) for image in capture.images)
    views = Views(rig.truth.silhouettes, colours)
    depth = rig.truth.depth_m.astype(np.float32)
    fast = HullTextureStage(rig.rig, TextureSettings(backend=backend))(views, depth)
    reference = hull_texture_reference(rig.rig, views, depth)
    differs = np.abs(fast - reference).max(axis=-1) > 0.02
    assert np.count_nonzero(differs) <= 0.02 * np.count_nonzero(np.isfinite(depth))
