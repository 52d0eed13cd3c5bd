from __future__ import annotations

import numpy as np
import pytest

from tests.stereo.synthetic_scene import RIG, car, render
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import triangulate
from vehrecon_jax.stereo.pointcloud import point_cloud_from_disparity


def test_points_lie_on_the_rendered_surfaces():
    scene = render([car(1.0, 12.0)])
    cloud = point_cloud_from_disparity(scene.disparity, RIG)
    assert len(cloud) == int(np.isfinite(scene.disparity).sum())
    road = scene.instance[cloud.pixels[:, 1], cloud.pixels[:, 0]] == -1
    np.testing.assert_allclose(cloud.points[road, 1], 1.65, atol=1e-3)  # y = camera height
    box = ~road
    assert np.all(cloud.points[box, 2] >= 12.0 - 2.1 - 1e-3)
    # index map and pixels agree
    u, v = cloud.pixels[:, 0], cloud.pixels[:, 1]
    np.testing.assert_array_equal(cloud.index_map[v, u], np.arange(len(cloud)))


def test_agrees_with_geometry_camera_triangulate():
    rng = np.random.default_rng(0)
    disparity = rng.uniform(2, 60, size=(7, 9)).astype(np.float32)
    cloud = point_cloud_from_disparity(disparity, RIG)
    u, v = cloud.pixels[:, 0].astype(float), cloud.pixels[:, 1].astype(float)
    expected = np.asarray(triangulate(RIG, u, v, cloud.disparity.astype(float)))
    np.testing.assert_allclose(cloud.points, expected, rtol=1e-5)


def test_depth_sigma_is_z_squared_over_fb():
    disparity = np.full((4, 5), 10.0, dtype=np.float32)
    cloud = point_cloud_from_disparity(disparity, RIG, sigma_disparity_px=1.0)
    z = RIG.fx * RIG.baseline / 10.0
    np.testing.assert_allclose(cloud.points[:, 2], z, rtol=1e-6)
    np.testing.assert_allclose(cloud.sigma, z**2 / (RIG.fx * RIG.baseline), rtol=1e-5)
    # the paper's Table: sigma_x about 1 m at 20 m for KITTI's rig (f 721.5 px, B 0.54 m)
    assert 20.0**2 / (721.5377 * 0.5327) == pytest.approx(1.04, abs=0.01)


def test_mask_selects_points_and_max_depth_drops_far_ones():
    disparity = np.full((4, 5), np.nan, dtype=np.float32)
    disparity[1, 1], disparity[2, 3], disparity[3, 4] = 20.0, 30.0, 1.0  # the last: 270 m
    cloud = point_cloud_from_disparity(disparity, RIG, max_depth_m=80.0)
    assert len(cloud) == 2
    mask = np.zeros((4, 5), dtype=bool)
    mask[2:, 2:] = True
    selected = cloud.indices_in_mask(mask)
    np.testing.assert_array_equal(cloud.pixels[selected], [[3, 2]])
    assert cloud.indices_in_mask(np.zeros((4, 5), dtype=bool)).size == 0
    with pytest.raises(InputError, match="differs from the image"):
        cloud.indices_in_mask(np.zeros((3, 5), dtype=bool))
    sub = cloud.subset(selected)
    assert len(sub) == 1 and sub.index_map[2, 3] == 0 and (sub.index_map >= 0).sum() == 1


@pytest.mark.parametrize("fill", [np.nan, 0.0, -1.0, np.inf])
def test_no_valid_disparity_is_a_clear_error(fill):
    with pytest.raises(InputError, match="no valid disparity"):
        point_cloud_from_disparity(np.full((6, 7), fill, dtype=np.float32), RIG, source="d.png")
    with pytest.raises(InputError, match="expected an \\(H, W\\)"):
        point_cloud_from_disparity(np.ones(5), RIG)
