"""The hull's inside tests against cases worked by hand: lines through a box, and points whose
nearest pixel is or is not on a one-pixel silhouette."""

from __future__ import annotations

import numpy as np

from station.subject.hull.cones import NEAR_M, box_interval, in_cone

LOW, HIGH = np.full(3, -1.0), np.full(3, 1.0)


def test_a_line_through_the_box_is_inside_between_its_faces():
    """Along z from z = −3 at twice the speed: inside from z = −1 to 1. Slanted, in x too: it
    leaves the x slab (at u = 1) before it enters the z one (at u = 2), so it misses."""
    origin = np.array([0.0, 0.5, -3.0])
    near, far = box_interval(origin, np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 1.0]]), LOW, HIGH)
    np.testing.assert_array_equal(near, [1.0, 2.0])
    np.testing.assert_array_equal(far, [2.0, 1.0])


def test_a_line_parallel_to_a_slab_keeps_the_others_interval_inside_it_and_misses_beside_it():
    direction = np.array([0.0, 0.0, 1.0])
    assert box_interval(np.array([0.0, 0.0, -3.0]), direction, LOW, HIGH) == (2.0, 4.0)
    near, far = box_interval(np.array([1.5, 0.0, -3.0]), direction, LOW, HIGH)
    assert near > far


def test_a_point_is_inside_where_its_nearest_pixel_is_on_the_silhouette():
    silhouette = np.zeros((4, 6), bool)
    silhouette[2, 3] = True
    x = np.array([3.0, 3.49, 2.51, 3.51, 3.0, 3.0, -0.6, 3.0])
    y = np.array([2.0, 2.49, 1.51, 2.0, 2.0, 2.0, 2.0, 2.0])
    z = np.array([1.0, 1.0, 1.0, 1.0, 0.9 * NEAR_M, 0.0, 1.0, -1.0])
    with np.errstate(all="raise"):
        inside, column, row = in_cone((x * np.abs(z), y * np.abs(z), z), silhouette)
    np.testing.assert_array_equal(inside, [True, True, True, False, False, False, False, False])
    np.testing.assert_array_equal(column[:4], [3, 3, 3, 4])
    np.testing.assert_array_equal(row[:4], [2, 2, 2, 2])
