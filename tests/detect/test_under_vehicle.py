"""Ground seen under a vehicle with ground clearance leaves the free-space grid; ground in front
of it and beside it stays."""

from __future__ import annotations

import numpy as np

from tests.stereo.synthetic_scene import CAMERA_HEIGHT, RIG, SHAPE, Box, render
from vehrecon_jax.config import SceneConfig
from vehrecon_jax.detect.detection import Detection, mask_box
from vehrecon_jax.detect.under_vehicle import ground_under_vehicles
from vehrecon_jax.stereo.freespace import grid_without
from vehrecon_jax.stereo.ground_plane import GROUND
from vehrecon_jax.stereo.scene_layout import scene_layout_from_disparity

CLEARANCE = 0.3
#: A crossing car's body, 0.3 m above the road: the camera sees the road under all of it.
BODY = Box((-2.0, 2.2), (CAMERA_HEIGHT - 1.5, CAMERA_HEIGHT - CLEARANCE), (12.0, 13.8))


def _scene():
    scene = render([BODY])
    layout = scene_layout_from_disparity(scene.disparity, RIG)
    mask = scene.instance == 0
    x1, y1, x2, _ = mask_box(mask)
    contact_row = RIG.cy + RIG.fy * CAMERA_HEIGHT / BODY.z[0]  # near edge meets the road
    detection = Detection(box=(x1, y1, x2, min(contact_row, SHAPE[0] - 1)), mask=mask)
    return layout, detection


def _without(layout, removed):
    return grid_without(
        layout.free_space,
        layout.cloud.points,
        layout.ground.labels,
        layout.frame,
        removed,
        SceneConfig(),
    )


def _footprint_cells(grid, margin: float):
    xs, ys = grid.cell_centers()
    # G: x forward (= z_C on a level road), y left (= -x_C)
    in_x = (xs > BODY.z[0] + margin) & (xs < BODY.z[1] - margin)
    in_y = (ys > -BODY.x[1] + margin) & (ys < -BODY.x[0] - margin)
    return np.ix_(in_x, in_y)


def test_ground_under_the_body_is_removed_and_its_cells_are_no_longer_free():
    layout, detection = _scene()
    cells = _footprint_cells(layout.free_space, margin=0.3)
    assert layout.free_space.rho[cells].max() > 0.9  # the problem: the footprint looks free

    removed = ground_under_vehicles(
        layout.cloud, layout.ground.labels, [detection], SHAPE, tolerance_px=1.0
    )
    assert removed.size > 0 and np.all(layout.ground.labels[removed] == GROUND)
    grid = _without(layout, removed)
    assert grid.rho[cells].max() == 0.0  # unknown now: no penalty for the position prior
    # every removed point lies behind the body's near face
    assert np.all(layout.cloud.points[removed, 2] > BODY.z[0] - 0.5)


def test_ground_in_front_and_outside_the_box_is_kept():
    layout, detection = _scene()
    removed = ground_under_vehicles(
        layout.cloud, layout.ground.labels, [detection], SHAPE, tolerance_px=1.0
    )
    grid = _without(layout, removed)
    xs, ys = grid.cell_centers()
    front = np.ix_((xs > 8.0) & (xs < BODY.z[0] - 0.6), (ys > -2.0) & (ys < 1.8))
    np.testing.assert_array_equal(grid.rho[front], layout.free_space.rho[front])
    assert grid.rho[front].min() > 0.9
    beside = np.ix_((xs > 12.5) & (xs < 13.5), (ys > 4.0) & (ys < 6.0))  # left of the box
    np.testing.assert_array_equal(grid.known[beside], layout.free_space.known[beside])


def test_no_detection_no_change():
    layout, _ = _scene()
    removed = ground_under_vehicles(layout.cloud, layout.ground.labels, [], SHAPE)
    assert removed.size == 0
    grid = _without(layout, removed)
    np.testing.assert_array_equal(grid.rho, layout.free_space.rho)
    np.testing.assert_array_equal(grid.n_ground, layout.free_space.n_ground)


def test_far_vehicle_keeps_the_ground_in_front_of_it_inside_a_loose_box():
    """At 30 m one pixel of disparity is 2.4 m of depth: the tolerance is capped in metres, so
    road 0.6-2 m in front of the body stays even when the box reaches down over it."""
    far = Box((-2.0, 2.2), (CAMERA_HEIGHT - 1.5, CAMERA_HEIGHT - CLEARANCE), (30.0, 31.8))
    scene = render([far])
    layout = scene_layout_from_disparity(scene.disparity, RIG)
    mask = scene.instance == 0
    x1, y1, x2, _ = mask_box(mask)
    loose_bottom = RIG.cy + RIG.fy * CAMERA_HEIGHT / 27.0  # the box covers the road from 27 m
    detection = Detection(box=(x1, y1, x2, loose_bottom), mask=mask)
    cloud, labels = layout.cloud, layout.ground.labels

    def removed_depths(tolerance_m):
        removed = ground_under_vehicles(cloud, labels, [detection], SHAPE, 1.0, tolerance_m)
        return cloud.points[removed, 2]

    assert np.all(removed_depths(0.25) > 30.0 - 0.3)
    assert np.any(removed_depths(np.inf) < 29.4)  # uncapped, 1 px clears road in front
