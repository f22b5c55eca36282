"""The fake rig: its views, virtual camera and truth agree with the body they are cast from."""

import cv2
import numpy as np
import pytest

from station.core.errors import StationError
from station.core.imageio import read_image
from station.core.rig import load_rig
from station.drivers import fake_rig
from station.drivers.fake_rig import FakeRig, write_rig_folder
from station.drivers.fake_subject import BODY, BodyPose, FakeSubject, cast_body, sway

SMALL = {"width": 160, "height": 120, "virtual_size": 128}
"""Views small enough for fast tests; the geometry scales with them."""


def _rotation_angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))


@pytest.mark.parametrize("views", [4, 8, 16])
def test_the_cameras_stand_evenly_on_a_ring_looking_at_the_body(views):
    rig = FakeRig(views=views, **SMALL)
    assert [c.name for c in rig.rig.cameras] == [f"cam{k:02d}" for k in range(views)]
    centres = np.array([c.pose.centre_m for c in rig.rig.cameras])
    np.testing.assert_allclose(np.hypot(centres[:, 0], centres[:, 2]), 2.2)
    azimuth_deg = np.degrees(np.arctan2(centres[:, 0], centres[:, 2])) % 360
    np.testing.assert_allclose(azimuth_deg, (np.arange(views) + 0.5) * 360 / views)
    capture = rig.read()
    assert len(capture.images) == views and capture.sequence == 0
    volume = rig.rig.volume_min_m, rig.rig.volume_max_m
    corners = np.array([[volume[(i >> a) & 1][a] for a in range(3)] for i in range(8)])
    for camera, image, silhouette in zip(rig.rig.cameras, capture.images, rig.truth.silhouettes, strict=True):
        assert image.shape == (120, 160, 3) and image.dtype == np.uint8
        # each camera sees the whole volume, the body inside it and off the image's edges
        pixels = camera.project(corners)
        assert np.all((pixels >= 0) & (pixels < (160, 120)))
        assert 0.02 < silhouette.mean() < 0.3
        assert not (silhouette[[0, -1]].any() or silhouette[:, [0, -1]].any())
        # world up is up in the image (OpenCV's rows grow downwards)
        head, hips = camera.project(np.array([[0.0, 0.3, 0.0], [0.0, -0.35, 0.0]]))
        assert head[1] < hips[1] and abs(head[0] - hips[0]) < 0.05


def test_the_body_stays_inside_the_capture_volume_as_it_sways():
    rig = FakeRig(views=4, fps=2.0, **SMALL)  # 12 captures: 6 s, a whole sway and one and a half nods
    masks = []
    for _ in range(12):
        rig.read()
        points = rig.truth.points_m[rig.truth.mask]
        assert np.all((points > rig.rig.volume_min_m) & (points < rig.rig.volume_max_m))
        masks.append(rig.truth.mask)
    assert not np.array_equal(masks[0], masks[3])


def test_the_default_virtual_camera_is_fake_subjects_camera():
    """At azimuth 0 and 1.3 m the virtual view is FakeSubject's frame, capture for capture."""
    rig = FakeRig(views=4, **SMALL)
    subject = FakeSubject(width=128, height=128)
    for _ in range(3):
        rig.read()
        frame = subject.read()
    truth = rig.truth
    np.testing.assert_array_equal(truth.mask, frame.mask)
    np.testing.assert_allclose(truth.depth_m[truth.mask], frame.depth_m[frame.mask], rtol=1e-6)
    np.testing.assert_allclose(truth.normals[truth.mask], subject.truth.normals[frame.mask], atol=1e-6)
    # the stripes fall by height: FakeSubject's from float32 depth, so a boundary pixel may flip
    same = np.all(truth.albedo_rgb == frame.texture_rgb, axis=-1)
    assert same.mean() > 0.999
    assert truth.albedo_rgb.dtype == np.float32 and np.all(truth.albedo_rgb[~truth.mask] == 0)


def test_virtual_truth_lies_on_the_posed_ellipsoids_seen_from_another_azimuth():
    rig = FakeRig(views=4, virtual_azimuth_deg=70.0, **SMALL)
    rig.read()
    rig.read()
    truth, pose = rig.truth, rig.pose(1)
    virtual = rig.true_rig.virtual
    assert np.isnan(truth.depth_m[~truth.mask]).all() and 0.2 < truth.mask.mean() < 0.8
    # z-depth is along the virtual camera's OpenCV +Z; the hit points back-project from it
    xs, ys = virtual.intrinsics.pixel_centres()
    k = virtual.intrinsics
    local = (
        np.stack([(xs - k.cx) / k.fx, (ys - k.cy) / k.fy, np.ones_like(xs)], -1) * truth.depth_m[..., None]
    )
    points = (local - virtual.pose.translation) @ virtual.pose.rotation
    np.testing.assert_allclose(points[truth.mask], truth.points_m[truth.mask], atol=1e-9)
    # every hit satisfies its ellipsoid's quadric (the body's pose applied by hand)
    hits = cast_body(*virtual.rays_world(), pose)
    for index, piece in enumerate(BODY):
        on = hits.part == index
        rotation = pose.head_rotation if piece.moves_with_head else pose.body_rotation
        pivot = np.array([0.0, 0.05, 0.0]) if piece.moves_with_head else np.zeros(3)
        centre = pose.body_rotation @ pivot + rotation @ (np.asarray(piece.centre) - pivot)
        body_frame = (truth.points_m[on] - centre) @ rotation / np.asarray(piece.radii)
        np.testing.assert_allclose(np.linalg.norm(body_frame, axis=-1), 1.0, atol=1e-9)
    # normals are unit, in the station's camera frame (+Y up, −Z forward): they face the camera
    normals = truth.normals[truth.mask]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-9)
    station_points = local[truth.mask] * np.array([1.0, -1.0, -1.0])
    assert np.all(np.sum(normals * station_points, axis=-1) < 0)


def _in_silhouette(pixels: np.ndarray, silhouette: np.ndarray) -> np.ndarray:
    """Whether each projected pixel (…, 2) rounds into the silhouette grown by one pixel."""
    grown = cv2.dilate(silhouette.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    h, w = silhouette.shape
    i = np.clip(np.rint(pixels[..., 0]).astype(int), 0, w - 1)
    j = np.clip(np.rint(pixels[..., 1]).astype(int), 0, h - 1)
    return grown[j, i]


def test_virtual_hits_project_inside_every_true_silhouette():
    rig = FakeRig(views=8, **SMALL)
    for _ in range(10):
        rig.read()
    points = rig.truth.points_m[rig.truth.mask]
    for camera, silhouette in zip(rig.true_rig.cameras, rig.truth.silhouettes, strict=True):
        assert _in_silhouette(camera.project(points), silhouette).all()
        # and a point off the body, beside the torso, falls outside some view
    beside = np.array([[0.45, -0.2, 0.0]])
    assert not all(
        _in_silhouette(c.project(beside), s).all()
        for c, s in zip(rig.true_rig.cameras, rig.truth.silhouettes, strict=True)
    )


def test_distorted_views_are_what_opencv_projects():
    distortion = (-0.25, 0.08, 0.002, -0.001, 0.01)
    rig = FakeRig(views=4, distortion=distortion, motion=False, **SMALL)
    pinhole = FakeRig(views=4, motion=False, **SMALL)
    rig.read()
    pinhole.read()
    assert all(c.distortion == distortion for c in rig.rig.cameras + rig.true_rig.cameras)
    points = rig.truth.points_m[rig.truth.mask]
    for camera, silhouette, straight in zip(
        rig.true_rig.cameras, rig.truth.silhouettes, pinhole.truth.silhouettes, strict=True
    ):
        rvec, _ = cv2.Rodrigues(camera.pose.rotation)
        pixels, _ = cv2.projectPoints(points, rvec, camera.pose.translation, camera.matrix, distortion)
        assert _in_silhouette(pixels[:, 0], silhouette).all()
        assert silhouette.sum() < straight.sum()  # barrel distortion (k1 < 0) draws the body in


def test_clean_silhouettes_are_exactly_where_the_image_differs_from_its_plate():
    rig = FakeRig(views=8, **SMALL)
    capture = rig.read()
    for image, plate, silhouette in zip(capture.images, rig.backgrounds, rig.truth.silhouettes, strict=True):
        np.testing.assert_array_equal(np.any(image != plate, axis=-1), silhouette)
        assert len(np.unique(plate.reshape(-1, 3), axis=0)) > 100  # a textured room, not a flat plate
    assert not rig.backgrounds[0].flags.writeable


def test_noise_speckles_the_plate_difference_with_the_asked_sigma():
    rig = FakeRig(views=4, noise=True, noise_codes=2.0, seed=3, **SMALL)
    capture = rig.read()
    for image, plate, silhouette in zip(capture.images, rig.backgrounds, rig.truth.silhouettes, strict=True):
        difference = image.astype(float) - plate
        background = difference[~silhouette]
        assert 0.95 < background.std() / 2.0 < 1.05 and abs(background.mean()) < 0.05
        assert np.any(difference != 0, axis=-1)[~silhouette].mean() > 0.95


def test_camouflage_makes_holes_in_a_plate_difference():
    def close_to_plate(rig: FakeRig) -> float:
        capture = rig.read()
        near = [
            (np.abs(image.astype(int) - plate).max(axis=-1) < 12)[silhouette].mean()
            for image, plate, silhouette in zip(
                capture.images, rig.backgrounds, rig.truth.silhouettes, strict=True
            )
        ]
        return float(min(near))

    assert close_to_plate(FakeRig(views=4, **SMALL)) == 0.0
    assert close_to_plate(FakeRig(views=4, camouflage=True, **SMALL)) > 0.05


def test_calibration_error_moves_each_reported_camera_by_the_asked_amount():
    exact = FakeRig(views=8, seed=4, **SMALL)
    off = FakeRig(views=8, seed=4, calibration_error_deg=0.5, calibration_error_mm=3.0, **SMALL)
    np.testing.assert_array_equal(off.true_rig.cameras[3].pose.rotation, exact.rig.cameras[3].pose.rotation)
    axes = []
    for told, true in zip(off.rig.cameras, off.true_rig.cameras, strict=True):
        turn = told.pose.rotation @ true.pose.rotation.T
        assert _rotation_angle_deg(turn) == pytest.approx(0.5, abs=1e-6)
        shift_mm = 1000 * np.linalg.norm(told.pose.centre_m - true.pose.centre_m)
        assert shift_mm == pytest.approx(3.0, abs=1e-6)
        axes.append(cv2.Rodrigues(turn)[0][:, 0])
        assert told.intrinsics == true.intrinsics
    assert np.linalg.matrix_rank(np.array(axes)) == 3  # random axes, not one
    np.testing.assert_array_equal(off.rig.virtual.pose.rotation, exact.rig.virtual.pose.rotation)
    # the images are rendered with the true poses
    for a, b in zip(off.read().images, exact.read().images, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_written_rig_folder_loads_and_holds_the_captures_read(tmp_path):
    options = {"views": 4, "noise": True, "calibration_error_deg": 0.3, "seed": 7, **SMALL}
    path = write_rig_folder(FakeRig(**options), tmp_path / "rig", captures=2)
    assert path == tmp_path / "rig" / "rig.json"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig"]  # no temporary folder left
    loaded = load_rig(path)
    fresh = FakeRig(**options)
    captures = [fresh.read(), fresh.read()]
    for k, (camera, told) in enumerate(zip(loaded.cameras, fresh.rig.cameras, strict=True)):
        assert camera.name == told.name and camera.intrinsics == told.intrinsics
        np.testing.assert_allclose(camera.pose.rotation, told.pose.rotation, atol=1e-15)
        np.testing.assert_allclose(camera.pose.translation, told.pose.translation, atol=1e-15)
        assert camera.background == tmp_path / "rig" / told.name / "background.png"
        np.testing.assert_array_equal(read_image(camera.background), fresh.backgrounds[k])
        frames = sorted((tmp_path / "rig" / told.name).glob("0*.png"))
        assert [p.name for p in frames] == ["000000.png", "000001.png"]
        assert camera.frames == str(tmp_path / "rig" / told.name)
        for frame, capture in zip(frames, captures, strict=True):
            np.testing.assert_array_equal(read_image(frame), capture.images[k])
    np.testing.assert_allclose(loaded.volume_min_m, fresh.rig.volume_min_m)
    np.testing.assert_allclose(loaded.virtual.pose.rotation, fresh.rig.virtual.pose.rotation)
    with pytest.raises(StationError, match="already exists"):
        write_rig_folder(fresh, tmp_path / "rig")


def test_a_failed_write_leaves_no_folder(tmp_path, monkeypatch):
    written = []

    def failing(path, pixels):
        written.append(path)
        if len(written) > 5:
            raise OSError("the disk went away")

    monkeypatch.setattr(fake_rig, "write_image", failing)
    with pytest.raises(OSError, match="went away"):
        write_rig_folder(FakeRig(views=4, **SMALL), tmp_path / "rig", captures=2)
    assert list(tmp_path.iterdir()) == []


def test_cast_body_takes_a_ray_per_origin():
    """Rays started part way along their own line meet the body that much sooner."""
    centre, rays = FakeRig(views=2, **SMALL).true_rig.cameras[0].rays_world()
    pose = BodyPose(np.zeros(3), *sway(0.7))
    whole = cast_body(centre, rays, pose)
    ahead_m = np.random.default_rng(0).uniform(0.0, 1.5, rays.shape[:2])
    late = cast_body(centre + ahead_m[..., None] * rays, rays, pose)
    np.testing.assert_array_equal(late.part, whole.part)
    np.testing.assert_allclose(late.distance_m, whole.distance_m - ahead_m, atol=1e-9)
    np.testing.assert_allclose(late.points_m, whole.points_m, atol=1e-9)


def test_the_truth_waits_for_a_capture():
    with pytest.raises(StationError, match="once it is read"):
        _ = FakeRig(views=2, **SMALL).truth


@pytest.mark.parametrize(
    "options",
    [
        {"views": 1},
        {"views": 2.5},
        {"width": 4},
        {"virtual_size": 0},
        {"focal_px": -100.0},
        {"fps": 0.0},
        {"ring_radius_m": 0.3},
        {"virtual_distance_m": 0.2},
        {"ring_height_m": float("nan")},
        {"noise_codes": -1.0},
        {"calibration_error_deg": 90.0},
        {"calibration_error_mm": -2.0},
        {"distortion": (0.1, 0.0, 0.0)},
        {"distortion": (-1.0, 0.0, 0.0, 0.0, 0.0)},
    ],
)
def test_bad_settings_are_refused_in_one_sentence(options):
    with pytest.raises(StationError) as error:
        FakeRig(**{**SMALL, **options})
    message = str(error.value)
    assert "\n" not in message and message.count(". ") == 0
