"""The viewpoint convention: vartheta = pi + rho - theta."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.geometry import viewpoint


@pytest.mark.parametrize(
    ("heading", "expected"),
    [(0.0, np.pi), (np.pi, 0.0), (-np.pi / 2, 3 * np.pi / 2), (np.pi / 2, np.pi / 2)],
)
def test_named_views_of_a_car_straight_ahead(heading, expected):
    # driving away -> we see the back; towards us -> the front; heading left -> its right side...
    vp = float(viewpoint.viewpoint_azimuth(np.array([15.0, 0.0]), heading))
    assert abs((vp - expected + np.pi) % (2 * np.pi) - np.pi) < 1e-5


def test_right_side_seen_when_car_heads_right():
    # car ahead heading to the camera's right (theta = -pi/2, forward = -y_G): its left points
    # away (+x_G), so the camera sees its right side, vartheta = 3 pi / 2
    vp = float(viewpoint.viewpoint_azimuth(np.array([10.0, 0.0]), -np.pi / 2))
    assert vp == pytest.approx(3 * np.pi / 2, abs=1e-5)


@given(st.floats(-np.pi, np.pi, exclude_max=True), st.floats(3, 40), st.floats(-10, 10))
def test_heading_from_viewpoint_inverts(theta, x, y):
    t = np.array([x, y], np.float32)
    vp = viewpoint.viewpoint_azimuth(t, theta)
    assert 0 <= float(vp) < 2 * np.pi + 1e-6
    back = float(viewpoint.heading_from_viewpoint(vp, t))
    assert abs((back - theta + np.pi) % (2 * np.pi) - np.pi) < 1e-4


def test_elevation_decreases_with_distance():
    near = float(viewpoint.viewpoint_elevation(np.array([5.0, 0.0]), 1.65))
    far = float(viewpoint.viewpoint_elevation(np.array([40.0, 0.0]), 1.65))
    assert near == pytest.approx(np.arctan2(1.65, 5.0), rel=1e-5) and far < near


def test_finite_gradient_at_the_camera_foot():
    import jax

    grad = jax.grad(lambda t: viewpoint.viewpoint_azimuth(t, 0.3))(jax.numpy.zeros(2))
    assert np.all(np.isfinite(np.asarray(grad)))
    assert float(viewpoint.ray_azimuth(np.zeros(2))) == 0.0
