"""Ground plane, ground frame G and vehicle frame V."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.geometry import ground

angles = st.floats(-np.pi, np.pi, exclude_max=True)


@st.composite
def planes(draw):
    """Road planes as KITTI sees them: tilted by up to 10 degrees, camera 1.2-2.2 m above."""
    pitch = draw(st.floats(-0.17, 0.17))
    roll = draw(st.floats(-0.17, 0.17))
    normal = np.array([np.sin(roll), -np.cos(roll) * np.cos(pitch), np.cos(roll) * np.sin(pitch)])
    return ground.GroundPlane(normal, draw(st.floats(1.2, 2.2)))


@given(planes())
def test_frame_is_orthonormal_and_right_handed(plane):
    frame = ground.GroundFrame.from_plane(plane)
    np.testing.assert_allclose(frame.rotation.T @ frame.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(frame.rotation[:, 2], plane.normal)
    # x_G looks forward (along z_C), y_G to the left (against x_C), origin on the plane
    assert frame.rotation[2, 0] > 0.9 and frame.rotation[0, 1] < -0.9
    assert plane.signed_distance(frame.origin) == pytest.approx(0.0, abs=1e-12)
    # the camera centre is straight above G's origin at the camera height
    np.testing.assert_allclose(frame.to_ground(np.zeros(3)), [0, 0, plane.offset], atol=1e-12)


@given(planes(), st.lists(st.floats(-30, 30), min_size=3, max_size=3))
def test_ground_camera_inverse(plane, xyz):
    frame = ground.GroundFrame.from_plane(plane)
    point = np.array(xyz)
    np.testing.assert_allclose(frame.to_ground(frame.to_camera(point)), point, atol=1e-9)


@given(angles, st.floats(-20, 20), st.floats(-20, 20))
def test_vehicle_ground_inverse(theta, x, y):
    points = np.random.default_rng(0).uniform(-3, 3, size=(5, 3)).astype(np.float32)
    t = np.array([x, y], np.float32)
    back = ground.ground_to_vehicle(t, theta, ground.vehicle_to_ground(t, theta, points))
    np.testing.assert_allclose(np.asarray(back), points, atol=1e-4)


def test_heading_convention():
    # theta = pi/2: the vehicle's forward axis is G's y (left)
    forward = ground.vehicle_to_ground(np.zeros(2), np.pi / 2, np.array([1.0, 0, 0]))
    np.testing.assert_allclose(np.asarray(forward), [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(
        np.asarray(ground.rotation_z(np.pi / 2)) @ [1, 0, 0], [0, 1, 0], atol=1e-6
    )


def test_level_frame_matches_kitti_axes():
    frame = ground.GroundFrame.level(1.65)
    # a point 10 m ahead and 2 m to the left on the road is at x_C = -2, y_C = 1.65, z_C = 10
    np.testing.assert_allclose(frame.to_camera(np.array([10.0, 2.0, 0.0])), [-2.0, 1.65, 10.0])


def test_plane_normal_oriented_up():
    plane = ground.GroundPlane.from_coefficients(0.0, 2.0, 0.0, -3.3)  # y = 1.65, normal down
    np.testing.assert_allclose(plane.normal, [0, -1, 0])
    assert plane.offset == pytest.approx(1.65)
    with pytest.raises(ValueError, match="non-zero"):
        ground.GroundPlane.from_coefficients(0, 0, 0, 1)


def test_wrap_angle_range():
    values = np.asarray(ground.wrap_angle(np.array([-np.pi, np.pi, 3 * np.pi + 0.1, -7.0])))
    assert np.all(values >= -np.pi) and np.all(values < np.pi)
    np.testing.assert_allclose(values[:2], [-np.pi, -np.pi], atol=1e-6)
