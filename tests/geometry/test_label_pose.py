"""State <-> KITTI label pose: exact round trips and agreement with the devkit's definitions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.geometry.test_camera import RIG
from tests.geometry.test_ground import planes
from vehrecon_jax.data import kitti
from vehrecon_jax.geometry import label_pose
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame, GroundPlane

angles = st.floats(-np.pi, np.pi, exclude_max=True)
RIG_NO_OFFSET = StereoRig(RIG.fx, RIG.fy, RIG.cx, RIG.cy, RIG.baseline, np.zeros(3))


def _angle_diff(a, b):
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


@given(planes(), angles, st.floats(2, 45), st.floats(-15, 15))
def test_state_label_state_roundtrip(plane, theta, x, y):
    frame = GroundFrame.from_plane(plane)
    location, rotation_y, alpha = label_pose.state_to_label_pose(frame, RIG, (x, y), theta)
    assert -np.pi <= rotation_y < np.pi and -np.pi <= alpha < np.pi
    t, theta_back = label_pose.label_pose_to_state(frame, RIG, location, rotation_y)
    np.testing.assert_allclose(t, [x, y], atol=1e-9)
    assert _angle_diff(theta_back, theta) < 1e-9
    assert -np.pi <= theta_back < np.pi


@pytest.mark.parametrize("theta", [-np.pi, -np.pi + 1e-9, np.pi - 1e-9, 0.0, np.pi / 2])
def test_roundtrip_at_the_wrap(theta):
    frame = GroundFrame.level(1.65)
    location, rotation_y, _ = label_pose.state_to_label_pose(frame, RIG, (12.0, 1.0), theta)
    _, back = label_pose.label_pose_to_state(frame, RIG, location, rotation_y)
    assert _angle_diff(back, theta) < 1e-9


@given(angles)
def test_level_road_relation(theta):
    """On a level road rotation_y = -theta - pi/2 (x_G = z_C, y_G = -x_C)."""
    frame = GroundFrame.level(1.65)
    _, rotation_y, _ = label_pose.state_to_label_pose(frame, RIG_NO_OFFSET, (10.0, 0.0), theta)
    assert _angle_diff(rotation_y, -theta - np.pi / 2) < 1e-9


def test_forward_axis_matches_devkit_box():
    """The devkit builds boxes as R_y(ry) @ corners with x along the length."""
    frame = GroundFrame.from_plane(
        GroundPlane(np.array([0.05, -0.99, 0.1]) / np.linalg.norm([0.05, -0.99, 0.1]), 1.7)
    )
    theta = 0.7
    _, ry, _ = label_pose.state_to_label_pose(frame, RIG, (15.0, -2.0), theta)
    r_y = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
    forward_devkit = r_y @ [1.0, 0, 0]
    forward_model = frame.rotation @ [np.cos(theta), np.sin(theta), 0]
    forward_model_xz = forward_model[[0, 2]] / np.linalg.norm(forward_model[[0, 2]])
    np.testing.assert_allclose(forward_devkit[[0, 2]], forward_model_xz, atol=1e-12)


def test_alpha_agrees_with_real_labels(kitti_data):
    """alpha = rotation_y - atan2(x, z) reproduces KITTI's alpha up to the labels' rounding.

    alpha and rotation_y are each rounded to 0.005, and the rounded location moves atan2(x, z) by
    up to ~0.001 rad at 8 m: 0.015 bounds the disagreement a correct formula can show.
    """
    count = 0
    for path in sorted((kitti_data / "object_vis/training/label_2").glob("*.txt")):
        for lab in kitti.read_labels(path):
            if lab.type == "DontCare":
                continue
            alpha = label_pose.alpha_from_rotation_y(lab.rotation_y, lab.location)
            assert _angle_diff(alpha, lab.alpha) < 0.015, (path.name, lab)
            count += 1
    assert count == 6


@given(angles, st.floats(-20, 20), st.floats(1, 60))
def test_alpha_rotation_y_inverse(ry, x, z):
    alpha = label_pose.alpha_from_rotation_y(ry, np.array([x, 1.6, z]))
    assert _angle_diff(label_pose.rotation_y_from_alpha(alpha, np.array([x, 1.6, z])), ry) < 1e-9


def test_alpha_equals_rotation_y_straight_ahead():
    assert label_pose.alpha_from_rotation_y(0.0, np.array([0.0, 1.6, 20.0])) == pytest.approx(0.0)
