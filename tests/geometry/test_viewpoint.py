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


# Off-axis cars (rho != 0), one per quadrant of G, worked out by hand from the picture, not from
# the formula: which part of the car faces the camera foot.
OFF_AXIS = [
    # (t_x, t_y), heading, expected vartheta, why
    ((10.0, 10.0), np.pi / 4, np.pi, "front-left, driving straight away along the ray: its back"),
    ((10.0, 10.0), -3 * np.pi / 4, 0.0, "front-left, driving straight at the camera: its front"),
    ((10.0, -10.0), 0.0, 3 * np.pi / 4, "front-right, heading +x: camera rear-left of it"),
    ((-10.0, 10.0), 0.0, 7 * np.pi / 4, "rear-left, heading +x: camera front-right of it"),
    ((-10.0, -10.0), np.pi / 2, 7 * np.pi / 4, "rear-right, heading +y: camera front-right"),
    ((0.0, 10.0), 0.0, 3 * np.pi / 2, "beside on the left, heading +x: its right side"),
]


@pytest.mark.parametrize(("t", "heading", "expected", "why"), OFF_AXIS)
def test_off_axis_views_by_hand(t, heading, expected, why):
    for fn in (viewpoint.viewpoint_azimuth, viewpoint.viewpoint_azimuth_numpy):
        vp = float(fn(np.array(t), heading))
        assert abs((vp - expected + np.pi) % (2 * np.pi) - np.pi) < 1e-5, why


@given(
    st.floats(-np.pi, np.pi, exclude_max=True),
    st.floats(-40, 40).filter(lambda v: abs(v) > 0.5),
    st.floats(-40, 40),
)
def test_viewpoint_is_the_direction_to_the_camera_in_the_vehicle_frame(theta, x, y):
    # an oracle by rotation instead of angle arithmetic: the camera foot seen from the vehicle,
    # -t, rotated into V by -theta; its azimuth is the viewpoint
    c, s_ = np.cos(theta), np.sin(theta)
    to_camera = -np.array([x, y])
    in_v = np.array([c * to_camera[0] + s_ * to_camera[1], -s_ * to_camera[0] + c * to_camera[1]])
    expected = np.arctan2(in_v[1], in_v[0]) % (2 * np.pi)
    vp = float(viewpoint.viewpoint_azimuth_numpy(np.array([x, y]), theta))
    assert abs((vp - expected + np.pi) % (2 * np.pi) - np.pi) < 1e-9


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
