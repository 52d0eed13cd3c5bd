"""The initial particle: minimum-area rectangle, most likely viewpoint and type mode."""

from __future__ import annotations

import cv2
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.inference.initialisation import (
    convex_hull,
    initial_heading,
    initial_particle,
    initial_position,
    initial_shape,
    minimum_area_rectangle,
    most_likely_viewpoint,
    viewpoint_bin_centres,
)


def rotated(points, angle):
    c, s = np.cos(angle), np.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def box_corners(centre, size, angle):
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * np.asarray(size) / 2
    return rotated(half, angle) + centre


def inside(points, rect, tol=1e-9):
    local = rotated(points - rect.centre, -rect.angle)
    return np.all(np.abs(local) <= rect.size / 2 + tol)


@settings(max_examples=40)
@given(st.integers(0, 2**32 - 1), st.integers(3, 60))
def test_minimum_area_rectangle_contains_all_points_and_matches_opencv(seed, n):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 2)) * rng.uniform(0.2, 3.0, 2) + rng.uniform(-20, 20, 2)
    rect = minimum_area_rectangle(points)
    assert inside(points, rect, tol=1e-7)
    (_, _), (w, h), _ = cv2.minAreaRect(points.astype(np.float32))
    area = rect.size[0] * rect.size[1]
    # OpenCV works in float32; ours is float64 and never larger than OpenCV's (up to rounding).
    # Rounding the inputs to float32 moves each side by up to |x| eps32, so the area by up to
    # (w + h) |x| eps32 per side: the absolute slack (a thin rectangle far from the origin was
    # found by hypothesis in CI: w = 2.8e-4 at |x| = 20).
    rounding = 2.0 * (w + h) * np.abs(points).max() * np.finfo(np.float32).eps
    assert area <= w * h * (1 + 1e-4) + 1e-6 + rounding
    assert area >= w * h * (1 - 1e-3) - 1e-5 - rounding


def test_minimum_area_rectangle_recovers_a_rotated_box():
    rng = np.random.default_rng(0)
    centre, size, angle = np.array([14.0, -2.5]), np.array([4.4, 1.8]), 0.7
    interior = rotated(rng.uniform(-0.5, 0.5, (500, 2)) * size, angle) + centre
    points = np.concatenate([interior, box_corners(centre, size, angle)])
    rect = minimum_area_rectangle(points)
    np.testing.assert_allclose(rect.centre, centre, atol=1e-9)
    np.testing.assert_allclose(sorted(rect.size), sorted(size), atol=1e-9)
    assert 0 <= rect.angle < np.pi / 2


def test_three_visible_sides_give_the_box_centre_not_the_point_mean():
    """Points on the back and both long sides (a U): the hull is the car's box outline."""
    length, width = 4.0, 1.8
    near_side = np.stack([np.linspace(0, length, 200), np.zeros(200)], 1)
    far_side = np.stack([np.linspace(0, length, 50), np.full(50, width)], 1)
    back = np.stack([np.zeros(80), np.linspace(0, width, 80)], 1)
    points = rotated(np.concatenate([near_side, far_side, back]), 0.3) + [10.0, 3.0]
    centre = initial_position(points)
    expected = rotated(np.array([[length / 2, width / 2]]), 0.3)[0] + [10.0, 3.0]
    np.testing.assert_allclose(centre, expected, atol=1e-5)
    assert np.linalg.norm(points.mean(0) - expected) > 0.4


def test_two_visible_sides_are_ambiguous_as_documented():
    """An L of points has a right-triangle hull: the box along the legs and the box along the
    hypotenuse have the same area (4 x 1.8 = 4.386 x 1.642), so the minimum-area box may be
    either; the sampler's +-1.5 m position interval covers the difference (about 0.8 m)."""
    side = np.stack([np.linspace(0, 4.0, 200), np.zeros(200)], 1)
    back = np.stack([np.zeros(80), np.linspace(0, 1.8, 80)], 1)
    points = np.concatenate([side, back])
    rect = minimum_area_rectangle(points)
    assert inside(points, rect, tol=1e-9)
    assert rect.size[0] * rect.size[1] == pytest.approx(4.0 * 1.8)
    candidates = [np.array([2.0, 0.9]), None]
    hyp = np.array([-4.0, 1.8]) / np.hypot(4.0, 1.8)
    normal = np.array([1.8, 4.0]) / np.hypot(4.0, 1.8)  # from the hypotenuse to the corner (0,0)
    height = 4.0 * 1.8 / np.hypot(4.0, 1.8)
    along = points @ hyp
    candidates[1] = (
        np.array([4.0, 0.0])
        + hyp * (along.max() + along.min() - 2 * (np.array([4.0, 0.0]) @ hyp)) / 2
        - normal * height / 2
    )
    assert min(np.linalg.norm(rect.centre - c) for c in candidates) < 1e-6
    assert np.linalg.norm(candidates[0] - candidates[1]) > 0.5


def test_degenerate_point_sets():
    one = minimum_area_rectangle(np.array([[1.0, 2.0]] * 5))
    np.testing.assert_array_equal(one.centre, [1.0, 2.0])
    np.testing.assert_array_equal(one.size, [0.0, 0.0])
    line = minimum_area_rectangle(np.array([[0.0, 0.0], [1.0, 1.0], [3.0, 3.0], [2.0, 2.0]]))
    np.testing.assert_allclose(line.centre, [1.5, 1.5], atol=1e-12)
    assert min(line.size) < 1e-12 and max(line.size) == pytest.approx(3 * np.sqrt(2))
    assert len(convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))) == 4
    with pytest.raises(ValueError):
        minimum_area_rectangle(np.zeros((0, 2)))


def test_initial_position_uses_the_mask_and_the_ground_frame():
    frame = GroundFrame.level(1.65)
    points_g = np.array(
        [[10.0, 1.0, 0.5], [12.0, 1.0, 0.3], [12.0, 2.0, 1.0], [10.0, 2.0, 0.2], [50.0, 50.0, 0.0]]
    )
    mask = np.array([True, True, True, True, False])
    points_c = np.asarray(frame.to_camera(points_g))
    np.testing.assert_allclose(initial_position(points_g, mask), [11.0, 1.5], atol=1e-6)
    np.testing.assert_allclose(
        initial_position(points_c, mask, ground=frame), [11.0, 1.5], atol=1e-5
    )
    with pytest.raises(InputError, match="no valid"):
        initial_position(points_g, np.zeros(5, bool))


def test_initial_heading_reproduces_the_most_likely_viewpoint():
    n_bins = 360
    probs = np.full(n_bins, 0.1)
    probs[250] = 5.0
    probs /= probs.sum()
    centre = float(viewpoint_bin_centres(n_bins)[250])
    assert centre == pytest.approx(np.deg2rad(250.5), abs=1e-6)  # the Observation's bins
    assert float(most_likely_viewpoint(probs)) == pytest.approx(centre)
    for translation in ([10.0, 0.0], [8.0, -6.0], [5.0, 7.0]):
        heading = initial_heading(probs, jnp.asarray(translation))
        assert -np.pi <= float(heading) < np.pi
        assert float(viewpoint_azimuth(jnp.asarray(translation), heading)) == pytest.approx(
            centre, abs=1e-5
        )


def test_initial_shape_is_the_mode_of_the_most_likely_type_and_particle_assembles():
    modes = np.arange(21, dtype=np.float32).reshape(7, 3)
    probs = np.array([0.1, 0.05, 0.4, 0.2, 0.1, 0.1, 0.05])
    np.testing.assert_array_equal(np.asarray(initial_shape(probs, modes)), modes[2])
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (100, 3)) + [20.0, -4.0, 0.0]
    viewpoints = np.eye(8)[3]
    particle = initial_particle(points, viewpoints, probs, modes)
    assert particle.translation.shape == (2,) and particle.shape.shape == (3,)
    assert particle.translation.dtype == jnp.float32 and particle.heading.dtype == jnp.float32
    assert float(viewpoint_azimuth(particle.translation, particle.heading)) == pytest.approx(
        3.5 * 2 * np.pi / 8, abs=1e-5
    )
