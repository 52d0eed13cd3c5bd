"""Pose errors and the pose criteria on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.eval.pose import (
    distance_bin_summary,
    heading_errors_deg,
    lateral_longitudinal_summary,
    pose_summary,
    position_errors,
)
from vehrecon_jax.geometry.camera import StereoRig


def kitti_rig():
    return StereoRig(721.5377, 721.5377, 609.5593, 172.854, 0.5372, np.array([0.06, 0.0, 0.0]))


@pytest.mark.parametrize(
    ("pred_deg", "ref_deg", "error_deg"),
    [
        (179.0, -179.0, 2.0),
        (-179.0, 179.0, 2.0),
        (10.0, -10.0, 20.0),
        (90.0, -90.0, 180.0),
        (-90.0, 90.0, 180.0),
        (350.0, 0.0, 10.0),
        (0.0, 0.0, 0.0),
        (-170.0, 175.0, 15.0),
    ],
)
def test_heading_error_wraps_at_180(pred_deg, ref_deg, error_deg):
    error = heading_errors_deg(math.radians(pred_deg), math.radians(ref_deg))
    assert float(error) == pytest.approx(error_deg, abs=1e-9)


@given(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0))
def test_heading_error_is_in_0_180_and_symmetric(a, b):
    e = float(heading_errors_deg(a, b))
    assert 0.0 <= e <= 180.0 + 1e-9
    assert e == pytest.approx(float(heading_errors_deg(b, a)), abs=1e-7)


def test_position_error_ignores_height_and_splits_along_the_ray():
    # reference straight ahead at 10 m; prediction 0.3 m farther, 0.4 m right, 0.5 m lower
    ref = [[0.0, 1.6, 10.0]]
    pred = [[0.4, 2.1, 10.3]]
    e = position_errors(pred, ref)
    assert e.euclidean[0] == pytest.approx(0.5)
    assert e.longitudinal[0] == pytest.approx(0.3)
    assert e.lateral[0] == pytest.approx(0.4)  # positive: to the right (x)
    assert e.distance[0] == pytest.approx(10.0)


def test_lateral_longitudinal_on_an_oblique_ray():
    # reference at 45 degrees to the left-front; prediction moved 1 m along the ray, then
    # 0.2 m across it to the left
    ref = np.array([[-5.0, 1.7, 5.0]])
    ray = np.array([-1.0, 0.0, 1.0]) / math.sqrt(2)
    left = np.array([-1.0, 0.0, -1.0]) / math.sqrt(2)
    pred = ref + 1.0 * ray + 0.2 * left
    e = position_errors(pred, ref)
    assert e.longitudinal[0] == pytest.approx(1.0)
    assert e.lateral[0] == pytest.approx(-0.2)
    assert e.euclidean[0] == pytest.approx(math.hypot(1.0, 0.2))
    assert e.distance[0] == pytest.approx(math.sqrt(50))


def test_camera_centre_moves_the_ray():
    ref = [[0.0, 1.6, 10.0]]
    pred = [[0.0, 1.6, 11.0]]
    e = position_errors(pred, ref, camera_centre=(-10.0, 0.0, 0.0))
    # ray (10, 0, 10)/|.|: the 1 m error along z splits equally
    assert e.longitudinal[0] == pytest.approx(1 / math.sqrt(2))
    assert abs(e.lateral[0]) == pytest.approx(1 / math.sqrt(2))


def test_tilted_plane_projection():
    up = (0.0, -math.cos(0.1), math.sin(0.1))  # road rising ahead by 0.1 rad
    ref = [[0.0, 0.0, 10.0]]
    pred = [[0.0, 0.0, 11.0]]
    e = position_errors(pred, ref, up=up)
    assert e.euclidean[0] == pytest.approx(math.cos(0.1))


def test_pose_summary_by_hand():
    d_t = [0.1, 0.3, 0.6, 0.8]
    d_theta = [1.0, 6.0, 12.0, 30.0]
    s = pose_summary(d_t, d_theta)
    assert s["n"] == 4
    assert (s["t25"], s["t50"], s["t75"]) == (25.0, 50.0, 75.0)
    assert (s["theta5"], s["theta10"], s["theta22_5"]) == (25.0, 50.0, 75.0)
    assert s["t75_theta5"] == 25.0  # only the first is right in both
    assert s["median_t_m"] == pytest.approx(0.45)
    # |d - 0.45| = 0.35, 0.15, 0.15, 0.35 -> median 0.25
    assert s["mad_t_m"] == pytest.approx(0.25 * 1.4826)
    assert s["median_theta_deg"] == pytest.approx(9.0)
    # |d - 9| = 8, 3, 3, 21 -> median 5.5
    assert s["mad_theta_deg"] == pytest.approx(5.5 * 1.4826)


def test_joint_criterion_needs_both_on_the_same_vehicle():
    s = pose_summary([0.1, 1.0], [10.0, 1.0])
    assert s["t75"] == 50.0 and s["theta5"] == 50.0 and s["t75_theta5"] == 0.0


def test_thresholds_are_strict():
    s = pose_summary([0.25, 0.5, 0.75], [5.0, 10.0, 22.5])
    assert s["t25"] == 0.0 and s["t75"] == pytest.approx(200 / 3)
    assert s["theta5"] == 0.0 and s["theta22_5"] == pytest.approx(200 / 3)


def test_empty_summary_is_none():
    s = pose_summary([], [])
    assert s["n"] == 0 and s["t25"] is None and s["median_t_m"] is None


def test_lateral_longitudinal_summary():
    s = lateral_longitudinal_summary([0.1, -0.3, 0.6, -0.1], [0.2, -0.6, 0.9, 0.4])
    assert (s["t25_lat"], s["t50_lat"], s["t75_lat"]) == (50.0, 75.0, 100.0)
    assert (s["t25_lon"], s["t50_lon"], s["t75_lon"]) == (25.0, 50.0, 75.0)


def test_distance_bins_with_depth_sigma_and_perpendicular():
    rig = kitti_rig()
    distance = [4.0, 5.0, 9.9, 10.0, 14.0, 19.0, 20.0, 35.0]
    d_t = [9.0, 0.1, 0.3, 0.2, 0.2, 0.4, 0.5, 0.7]
    d_theta = [90.0, 1.0, 2.0, 3.0, 3.0, 2.0, 4.0, 6.0]
    rows = distance_bin_summary(distance, d_t, d_theta, rig)
    assert [r["bin"] for r in rows] == ["5-10", "10-15", "15-20", ">20"]
    assert [r["n"] for r in rows] == [2, 2, 1, 2]  # 4 m is in no bin
    assert rows[0]["median_t_m"] == pytest.approx(0.2)
    assert rows[0]["median_theta_deg"] == pytest.approx(1.5)
    fb = 721.5377 * 0.5372
    # the paper's sigma_x row: 0.06-0.26, 0.26-0.58, 0.58-1.03, > 1.03 m
    assert rows[0]["sigma_x_m"] == pytest.approx([25 / fb, 100 / fb])
    assert [round(v, 2) for v in rows[0]["sigma_x_m"]] == [0.06, 0.26]
    assert [round(v, 2) for v in rows[2]["sigma_x_m"]] == [0.58, 1.03]
    assert rows[3]["sigma_x_m"][1] is None and round(rows[3]["sigma_x_m"][0], 2) == 1.03
    # perpendicular of 1.5 degrees over 5-10 m: the paper's 0.13-0.26
    assert [round(v, 2) for v in rows[0]["perpendicular_m"]] == [0.13, 0.26]
    assert rows[3]["perpendicular_m"][0] == pytest.approx(20 * math.tan(math.radians(5.0)))


def test_distance_bins_without_rig_or_vehicles():
    rows = distance_bin_summary([], [], [], None)
    assert all(r["n"] == 0 and r["median_t_m"] is None for r in rows)
    assert all(r["sigma_x_m"] == [None, None] for r in rows)


@given(st.floats(-5.0, 5.0), st.floats(0.0, 2 * math.pi), st.floats(0.05, 2.0))
def test_camera_xz_error_vs_the_road_plane_within_half_a_percent_at_5_degrees(
    tilt_deg, angle, size
):
    """The documented choice: on a road tilted by up to 5 degrees (boxes standing on it), the
    error in the camera x-z plane differs from the in-plane error by under 0.4 % (1 - cos 5).
    """
    tilt = math.radians(tilt_deg)
    up = np.array([0.0, -math.cos(tilt), math.sin(tilt)])
    slope = np.array([0.0, math.sin(tilt), math.cos(tilt)])  # in the plane, forward
    side = np.array([1.0, 0.0, 0.0])
    ref = np.array([[1.0, 1.65, 0.0]]) + 12.0 * slope
    pred = ref + size * (math.cos(angle) * slope + math.sin(angle) * side)
    in_plane = position_errors(pred, ref, up=up).euclidean[0]
    camera_xz = position_errors(pred, ref).euclidean[0]
    assert in_plane == pytest.approx(size)
    assert abs(camera_xz - in_plane) <= (1 - math.cos(math.radians(5.0))) * in_plane + 1e-12


def test_perpendicular_undefined_beyond_90_degrees():
    import numpy as np

    from vehrecon_jax.eval.pose import distance_bin_summary

    rows = distance_bin_summary(
        np.array([7.0, 8.0]), np.array([0.1, 0.2]), np.array([120.0, 130.0]), None
    )
    assert rows[0]["n"] == 2 and rows[0]["perpendicular_m"] == [None, None]
