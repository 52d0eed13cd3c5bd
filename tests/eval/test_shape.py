"""Shape criteria: box frame of a label, dimension errors, Velodyne RMSE, keypoint RMSE."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.eval.shape import (
    box_to_camera,
    camera_to_box,
    dimension_errors,
    inside_box,
    keypoint_rms,
    keypoint_rmse,
    rmse_summary,
    surface_distances,
    velodyne_surface_rmse,
)

H, W, L = 1.5, 1.8, 4.0


def kitti_corners(location, ry, h, w, length):
    """The devkit's 3D box corners: R_y(ry) [x; y; z] + t with x along l, y down, z along w."""
    x = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * length / 2
    y = np.array([0, 0, 0, 0, -1, -1, -1, -1]) * h
    z = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * w / 2
    c, s = math.cos(ry), math.sin(ry)
    r = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return (r @ np.stack([x, y, z])).T + np.asarray(location)


def test_box_frame_matches_the_devkit_corners():
    location, ry = np.array([2.0, 1.6, 15.0]), 0.7
    corners_v = camera_to_box(kitti_corners(location, ry, H, W, L), location, ry)
    # devkit x -> forward, devkit z (width) -> left, devkit -y -> up
    expected = np.stack(
        [
            np.array([1, 1, -1, -1, 1, 1, -1, -1]) * L / 2,
            np.array([1, -1, -1, 1, 1, -1, -1, 1]) * W / 2,
            np.array([0, 0, 0, 0, 1, 1, 1, 1]) * H,
        ],
        axis=1,
    )
    np.testing.assert_allclose(corners_v, expected, atol=1e-12)
    assert inside_box(corners_v, (H, W, L), margin_m=1e-9).all()  # corners lie on the border


@given(st.floats(-math.pi, math.pi), st.lists(st.floats(-20, 20), min_size=3, max_size=3))
def test_box_frame_round_trip(ry, location):
    points = np.array([[1.0, 2.0, 3.0], [-4.0, 0.5, 9.0]])
    back = box_to_camera(camera_to_box(points, location, ry), location, ry)
    np.testing.assert_allclose(back, points, atol=1e-9)


def test_inside_box_margin():
    points = np.array([[2.05, 0.0, 0.5], [0.0, 0.0, -0.05], [0.0, 0.0, 0.5]])
    assert list(inside_box(points, (H, W, L))) == [False, False, True]
    assert list(inside_box(points, (H, W, L), margin_m=0.1)) == [True, True, True]


def test_dimension_errors_by_hand():
    pred = [[1.5, 1.8, 4.0], [1.4, 2.0, 4.6]]
    ref = [[1.6, 1.7, 4.2], [1.5, 1.8, 4.0]]
    e = dimension_errors(pred, ref)
    assert e["length_m"] == pytest.approx((0.2 + 0.6) / 2)
    assert e["width_m"] == pytest.approx((0.1 + 0.2) / 2)
    assert e["height_m"] == pytest.approx((0.1 + 0.1) / 2)
    assert dimension_errors([], [])["length_m"] is None


def inner_box_mesh(shrink=0.1):
    """The reference box shrunk by ``shrink`` on every side, in the vehicle frame V."""
    mesh = trimesh.creation.box(extents=(L - 2 * shrink, W - 2 * shrink, H - 2 * shrink))
    mesh.apply_translation((0.0, 0.0, H / 2))
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def face_points(inset=0.001):
    """Points on five faces of the reference box (not the bottom), ``inset`` inside it, over
    the central parts of the faces (whose nearest mesh part is the parallel inner face).
    """
    g = np.linspace(-0.4, 0.4, 5)
    zs = np.linspace(0.5, 1.0, 4)
    pts = []
    for sign in (-1, 1):
        pts += [[sign * (L / 2 - inset), y, z] for y in g for z in zs]  # front / back
        pts += [[x * 3, sign * (W / 2 - inset), z] for x in g for z in zs]  # sides
    pts += [[x * 3, y, H - inset] for x in g for y in g]  # roof
    return np.array(pts)


def test_velodyne_rmse_known_distance():
    """Every vehicle point lies 0.1 - 0.001 m from the fitted (shrunk) box; points outside the
    reference box (road, a neighbour) are left out.
    """
    location, ry = np.array([1.0, 1.65, 12.0]), 0.7
    vehicle_v = face_points()
    clutter_v = np.array([[0.0, 0.0, -0.3], [8.0, 0.0, 0.5], [0.0, 3.0, 1.0]])
    points = box_to_camera(np.vstack([vehicle_v, clutter_v]), location, ry)
    vertices, faces = inner_box_mesh()
    rmse, n = velodyne_surface_rmse(points, location, ry, (H, W, L), location, ry, vertices, faces)
    assert n == len(vehicle_v)
    assert rmse == pytest.approx(0.099, abs=1e-6)
    # a flipped estimate of a symmetric shape gives the same error
    rmse_flipped, _ = velodyne_surface_rmse(
        points, location, ry, (H, W, L), location, ry + math.pi, vertices, faces
    )
    assert rmse_flipped == pytest.approx(0.099, abs=1e-6)


def test_velodyne_rmse_follows_the_estimated_pose():
    """Moving the estimate 0.05 m up brings the roof points 0.05 m closer and moves the side
    points' nearest faces by nothing (the sampled heights stay within the shrunk faces).
    """
    location, ry = np.array([0.0, 1.65, 10.0]), 0.0
    roof = np.array([[x, y, H - 0.001] for x in (-1.0, 0.0, 1.0) for y in (-0.4, 0.4)])
    points = box_to_camera(roof, location, ry)
    vertices, faces = inner_box_mesh()
    moved = location + np.array([0.0, -0.05, 0.0])  # camera y is down
    rmse, n = velodyne_surface_rmse(points, location, ry, (H, W, L), moved, ry, vertices, faces)
    assert n == 6 and rmse == pytest.approx(0.049, abs=1e-6)


def test_velodyne_rmse_without_points():
    vertices, faces = inner_box_mesh()
    rmse, n = velodyne_surface_rmse(
        np.zeros((0, 3)), (0, 0, 10), 0.0, (H, W, L), (0, 0, 10), 0.0, vertices, faces
    )
    assert rmse is None and n == 0


def test_surface_distance_is_exact_at_edges_and_corners():
    vertices, faces = inner_box_mesh(shrink=0.0)
    corner = np.array([[L / 2 + 0.3, W / 2 + 0.4, H]])  # beyond a vertical edge, roof height
    assert surface_distances(corner, vertices, faces)[0] == pytest.approx(0.5, abs=1e-6)


def test_rmse_summary():
    s = rmse_summary([0.1, None, 0.3, 0.2, 0.6])
    assert s == {"median_m": pytest.approx(0.25), "mean_m": pytest.approx(0.3), "n": 4}


def test_keypoint_rmse_by_hand():
    pred = np.zeros((2, 2, 3))
    ref = np.zeros((2, 2, 3))
    ref[0, 0] = (3.0, 4.0, 0.0)  # vehicle 0: errors 5 and 0 -> d_rms = sqrt(25 / 2)
    d = keypoint_rms(pred, ref)
    np.testing.assert_allclose(d, [math.sqrt(12.5), 0.0])
    # eps = sqrt((12.5 + 0) / 2) = 2.5
    assert keypoint_rmse(d) == pytest.approx(2.5)


def test_keypoint_rms_with_missing_references():
    pred = np.zeros((2, 2, 3))
    ref = np.zeros((2, 2, 3))
    ref[0, 0] = (3.0, 4.0, 0.0)
    d = keypoint_rms(pred, ref, visible=[[True, False], [False, False]])
    assert d[0] == pytest.approx(5.0) and np.isnan(d[1])
    assert keypoint_rmse(d) == pytest.approx(5.0)


def test_surface_distances_agree_with_trimesh():
    """The package's distance against trimesh's closest points, on a bumpy closed mesh: equal
    but for near-ties of the nearest-face ranking (triangle._pack: relative resolution 2**-14
    of the squared distance for 320 faces, so at most ~3e-5 relative on the distance).
    """
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    rng = np.random.default_rng(3)
    vertices = mesh.vertices * rng.uniform(0.8, 1.2, (len(mesh.vertices), 1))
    points = rng.normal(0.0, 1.0, (500, 3)) * rng.uniform(0.1, 2.0, (500, 1))
    ours = surface_distances(points, vertices, mesh.faces)
    _, reference, _ = trimesh.proximity.closest_point(
        trimesh.Trimesh(vertices, mesh.faces, process=False), points
    )
    np.testing.assert_allclose(ours, reference, rtol=4e-5, atol=2e-6)
    assert np.median(np.abs(ours - reference)) < 1e-6
