"""The relight stage's float64 reference: eq. 4 by hand, lights behind the surface, bad input."""

import numpy as np
import pytest

from station.core.errors import StationError
from station.core.frames import Intrinsics, SubjectFrame
from station.core.lightset import LightSet
from station.core.material import Material
from station.subject.normals import NormalsSettings, NormalsStage
from station.subject.relight import RelightSettings, RelightStage


def _one_light(direction, power=1.0):
    d = np.asarray(direction, float)[None] / np.linalg.norm(direction)
    return LightSet(d, np.full((1, 3), power), np.ones(1))


def test_phong_matches_a_hand_computed_pixel():
    """One pixel, one light, every term of eq. 4 computed by hand."""
    k = Intrinsics(100.0, 100.0, 2.0, 2.0, 4, 4)
    depth = np.full((4, 4), 2.0, np.float32)
    texture = np.full((4, 4, 3), 0.5, np.float32)
    frame = SubjectFrame(depth, texture, k, 0.0, 0, "test")
    normals = NormalsStage(NormalsSettings(backend="numpy"))(frame)
    material = Material(ka=0.0, kd=0.3, ks=0.7, shininess=8.0, attenuation_k=2.0)
    light_dir = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
    relit = RelightStage(material, RelightSettings(backend="numpy"))(
        frame, normals, _one_light(light_dir, power=4.0)
    )
    row, col = 1, 2
    n = np.array([0.0, 0.0, 1.0])
    p = normals.points_m[row, col].astype(float)
    v = -p / np.linalg.norm(p)
    r = 2 * (n @ light_dir) * n - light_dir
    expected = 0.5 * 4.0 * (0.3 * (n @ light_dir) + 0.7 * max(r @ v, 0) ** 8) / 2.0
    np.testing.assert_allclose(relit.linear_rgb[row, col], expected, rtol=1e-5)


def test_lights_behind_the_surface_and_ambient():
    k = Intrinsics(100.0, 100.0, 2.0, 2.0, 4, 4)
    frame = SubjectFrame(np.full((4, 4), 1.0, np.float32), np.ones((4, 4, 3), np.float32), k, 0.0, 0, "t")
    normals = NormalsStage(NormalsSettings(backend="numpy"))(frame)
    behind = LightSet(np.array([[0.0, 0.0, -1.0]]), np.ones((1, 3)), np.ones(1), ambient_rgb=np.full(3, 0.1))
    relit = RelightStage(Material(ka=2.0), RelightSettings(backend="numpy"))(frame, normals, behind)
    np.testing.assert_allclose(relit.linear_rgb, 2.0 * np.pi * 0.1, rtol=1e-6)


def test_relight_refuses_a_bad_rotation():
    with pytest.raises(StationError, match="rotation"):
        RelightStage(rotation=np.ones((3, 3)))
    with pytest.raises(StationError, match="attenuation_k=0"):
        Material(attenuation_k=0.0)
