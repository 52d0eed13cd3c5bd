from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.stereo.synthetic_scene import RIG, car, render
from vehrecon_jax.config import SceneConfig
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.ground import GroundPlane
from vehrecon_jax.stereo.ground_plane import (
    GROUND,
    IGNORED,
    OBJECT,
    classify_points,
    fit_ground_plane,
    fit_plane_ransac,
    plane_difference,
)
from vehrecon_jax.stereo.pointcloud import point_cloud_from_disparity


def plane_points(normal, offset, n, rng, noise=0.02):
    """Points on n.X + d = 0 over the road area in front of the camera, with Gaussian noise."""
    normal = np.asarray(normal) / np.linalg.norm(normal)
    xz = np.stack([rng.uniform(-10, 10, n), rng.uniform(3, 30, n)], axis=1)
    y = -(offset + normal[0] * xz[:, 0] + normal[2] * xz[:, 1]) / normal[1]
    points = np.stack([xz[:, 0], y, xz[:, 1]], axis=1)
    return points + rng.normal(0, noise, size=points.shape)


@settings(max_examples=15)
@given(
    tilt_x=st.floats(-8.0, 8.0),
    tilt_z=st.floats(-8.0, 8.0),
    height=st.floats(1.3, 2.1),
    outlier_share=st.floats(0.0, 0.45),
    seed=st.integers(0, 1000),
)
def test_plane_with_outliers_is_recovered(tilt_x, tilt_z, height, outlier_share, seed):
    rng = np.random.default_rng(seed)
    ax, az = np.radians(tilt_x), np.radians(tilt_z)
    normal = np.array([np.sin(ax), -np.cos(ax) * np.cos(az), np.sin(az)])
    truth = GroundPlane.from_coefficients(*normal, height)
    n_in = 3000
    n_out = int(n_in * outlier_share / (1 - outlier_share))
    inliers = plane_points(truth.normal, truth.offset, n_in, rng)
    outliers = np.stack(
        [rng.uniform(-10, 10, n_out), rng.uniform(-3, 2.5, n_out), rng.uniform(3, 30, n_out)], 1
    )
    config = SceneConfig(seed=seed, max_plane_tilt_deg=15.0)
    plane, n_inliers, rms = fit_plane_ransac(np.concatenate([inliers, outliers]), config)
    angle, dh = plane_difference(plane, truth)
    assert angle < 0.3 and dh < 0.02
    assert n_inliers >= 0.9 * n_in
    assert rms < 0.05


def test_prior_rejects_walls_and_far_planes():
    rng = np.random.default_rng(0)
    wall = np.stack([np.full(500, -3.0), rng.uniform(-1, 1.6, 500), rng.uniform(3, 30, 500)], 1)
    with pytest.raises(InputError, match="no plane within"):
        fit_plane_ransac(wall, SceneConfig())
    low = plane_points([0.0, -1.0, 0.0], 4.0, 500, rng)  # 4 m below the camera
    with pytest.raises(InputError, match="camera height|no road surface|left the prior"):
        fit_plane_ransac(low, SceneConfig())
    with pytest.raises(InputError, match="at least 3"):
        fit_plane_ransac(np.full((5, 3), np.nan), SceneConfig())


def test_split_of_a_rendered_scene():
    scene = render([car(1.0, 12.0), car(-3.0, 20.0)])
    cloud = point_cloud_from_disparity(scene.disparity, RIG, max_depth_m=80.0)
    fit = fit_ground_plane(cloud)
    angle, dh = plane_difference(fit.plane, GroundPlane(np.array([0.0, -1.0, 0.0]), 1.65))
    assert angle < 0.05 and dh < 0.005
    on_road = scene.instance[cloud.pixels[:, 1], cloud.pixels[:, 0]] == -1
    assert np.all(fit.labels[on_road] == GROUND)
    car_points = ~on_road
    high = car_points & (fit.height > 0.3)  # lower ones of the far car: within 2 sigma_h
    assert np.all(fit.labels[high] == OBJECT)
    assert np.mean(fit.labels[car_points] == OBJECT) > 0.9


def test_height_tolerance_grows_with_depth_sigma():
    plane = GroundPlane(np.array([0.0, -1.0, 0.0]), 1.65)
    # two points 0.3 m above the road: near (small sigma) and far (large sigma)
    points = np.array([[0.0, 1.35, 8.0], [0.0, 1.35, 60.0], [0.0, 1.35 - 3.5, 8.0], [0, 2.0, 8.0]])
    sigma = points[:, 2] ** 2 / (RIG.fx * RIG.baseline)
    labels, height = classify_points(plane, points, sigma, SceneConfig())
    np.testing.assert_allclose(height[:2], 0.3, atol=1e-6)
    assert labels[0] == OBJECT  # sigma_h = 1.35/8 * 0.24 = 0.04 m: 0.3 m is clearly above
    assert labels[1] == GROUND  # sigma_h = 1.35/60 * 13 = 0.3 m: indistinguishable from road
    assert labels[2] == IGNORED  # 3.8 m high: a canopy, not counted
    assert labels[3] == IGNORED  # 0.35 m below the road: a mismatch


@pytest.mark.shared
def test_kitti_000046_plane_matches_reference(kitti_data):
    from vehrecon_jax.data.kitti import read_calib, read_disparity_png

    root = kitti_data / "stereo2015_000046"
    rig = read_calib(root / "calib/000046_10.txt").rig
    # the ground-truth disparity keeps this test independent of the matcher and fast
    cloud = point_cloud_from_disparity(read_disparity_png(root / "disp_occ_0/000046_10.png"), rig)
    fit = fit_ground_plane(cloud)
    values = (root / "planes/000046_10.txt").read_text().split("\n")[3].split()
    reference = GroundPlane.from_coefficients(*(float(v) for v in values))
    angle, dh = plane_difference(fit.plane, reference)
    assert angle < 2.0 and dh < 0.10
