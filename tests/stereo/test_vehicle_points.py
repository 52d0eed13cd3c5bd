from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from tests.stereo.synthetic_scene import RIG, Box, car, render
from vehrecon_jax.config import SceneConfig, StereoConfig
from vehrecon_jax.errors import InputError
from vehrecon_jax.stereo.scene_layout import scene_layout_from_disparity
from vehrecon_jax.stereo.vehicle_points import (
    NoVehiclePoints,
    extract_vehicle_points,
    voxel_subsample,
)

CAR = car(1.0, 12.0)
WALL = Box((-8.0, 8.0), (-1.0, 1.65), (30.0, 30.5))  # background seen past the car's edges


@pytest.fixture(scope="module")
def layout():
    scene = render([CAR, WALL])
    return scene, scene_layout_from_disparity(scene.disparity, RIG)


def box_of(mask):
    rows, cols = np.nonzero(mask)
    return (cols.min(), rows.min(), cols.max(), rows.max())


def test_leaking_ground_and_background_are_removed(layout):
    scene, lay = layout
    truth = scene.instance == 0
    sloppy = ndimage.binary_dilation(truth, iterations=6)  # leaks road below, wall beside
    everything = SceneConfig(max_vehicle_points=10**6)  # no subsampling here
    obs = extract_vehicle_points(
        lay.cloud, lay.ground, lay.frame, sloppy, box_of(truth), everything
    )
    x, y, z = obs.points[:, 0], obs.points[:, 1], obs.points[:, 2]
    tol = 0.05
    assert np.all((x >= CAR.x[0] - tol) & (x <= CAR.x[1] + tol))
    assert np.all((z >= CAR.z[0] - tol) & (z <= CAR.z[1] + tol))
    assert np.all((y >= CAR.y[0] - tol) & (y <= CAR.y[1] + tol))
    assert obs.n_mask_points > len(obs.points)  # something was removed
    assert len(obs.points) > 0.8 * (truth & np.isfinite(scene.disparity)).sum()
    # sigma_x = Z^2 sigma_disp / (f B), with the default sigma_disp of the layout
    sigma_disparity = StereoConfig().sigma_disparity_px
    np.testing.assert_allclose(
        obs.sigma, obs.points[:, 2] ** 2 * sigma_disparity / (RIG.fx * RIG.baseline), rtol=1e-4
    )


def test_right_box_is_shifted_by_the_disparity(layout):
    scene, lay = layout
    truth = scene.instance == 0
    left_box = box_of(truth)
    obs = extract_vehicle_points(lay.cloud, lay.ground, lay.frame, truth, left_box)
    # the car's rear face (z = 9.9) spans the box: disparity fB/9.9 at both ends
    d = RIG.fx * RIG.baseline / CAR.z[0]
    np.testing.assert_allclose(obs.right_box[[0, 2]], np.array(left_box)[[0, 2]] - d, atol=1.0)
    np.testing.assert_array_equal(obs.right_box[[1, 3]], np.array(left_box)[[1, 3]])


def test_subsampling_keeps_at_most_the_maximum(layout):
    scene, lay = layout
    truth = scene.instance == 0
    config = SceneConfig(max_vehicle_points=300)
    obs = extract_vehicle_points(lay.cloud, lay.ground, lay.frame, truth, box_of(truth), config)
    assert 100 < len(obs.points) <= 300
    full = extract_vehicle_points(lay.cloud, lay.ground, lay.frame, truth, box_of(truth))
    assert full.points[:, 2].min() == pytest.approx(obs.points[:, 2].min(), abs=0.15)
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 1, size=(5000, 3))
    kept = voxel_subsample(points, 500)
    assert kept.size <= 500 and np.unique(kept).size == kept.size
    np.testing.assert_array_equal(voxel_subsample(points[:10], 500), np.arange(10))


def test_empty_or_unusable_masks_raise_no_vehicle_points(layout):
    scene, lay = layout
    box = (10, 10, 50, 50)
    with pytest.raises(NoVehiclePoints, match="mask is empty"):
        extract_vehicle_points(
            lay.cloud, lay.ground, lay.frame, np.zeros(scene.instance.shape, bool), box
        )
    sky = np.zeros(scene.instance.shape, bool)
    sky[:5, :40] = True  # above the horizon: the rays hit nothing, no disparity
    assert np.isnan(scene.disparity[:5, :40]).all()
    with pytest.raises(NoVehiclePoints, match="has a valid disparity"):
        extract_vehicle_points(lay.cloud, lay.ground, lay.frame, sky, box)
    road = np.zeros(scene.instance.shape, bool)
    road[-20:, 300:340] = True
    with pytest.raises(NoVehiclePoints, match="ground"):
        extract_vehicle_points(lay.cloud, lay.ground, lay.frame, road, box)
    assert issubclass(NoVehiclePoints, InputError)
