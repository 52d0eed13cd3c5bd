"""Pictures: drawn where the model projects, footprints match the model, PNGs are written."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax import viz
from vehrecon_jax.data.kitti import read_image
from vehrecon_jax.geometry.camera import StereoRig, project
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.shape import load_shape_model
from vehrecon_jax.state import VehicleState

RIG = StereoRig(721.5377, 721.5377, 609.5593, 172.854, 0.5327, np.zeros(3))
FRAME = GroundFrame.level(1.65)


@pytest.fixture(scope="module")
def model():
    return load_shape_model()


def test_wireframe_drawn_inside_projected_hull(model):
    state = VehicleState.create([12.0, 1.0], 0.4, np.zeros(model.n_components))
    image = np.zeros((375, 1242, 3), np.uint8)
    drawn = viz.draw_wireframes(image, RIG, FRAME, model, [state], 1.65)
    changed = np.argwhere(drawn.any(axis=2))
    assert len(changed) > 200
    uv = np.asarray(project(RIG, viz.model_keypoints_camera(model, FRAME, state)))
    assert changed[:, 1].min() >= uv[:, 0].min() - 3 and changed[:, 1].max() <= uv[:, 0].max() + 3
    assert changed[:, 0].min() >= uv[:, 1].min() - 3 and changed[:, 0].max() <= uv[:, 1].max() + 3
    assert not image.any()  # the input is left alone


def test_vehicle_behind_camera_is_skipped(model):
    state = VehicleState.create([-10.0, 0.0], 0.0, np.zeros(model.n_components))
    image = np.zeros((50, 60, 3), np.uint8)
    assert not viz.draw_wireframes(image, RIG, FRAME, model, [state], 1.65).any()


def test_footprint_is_the_model_extent(model):
    state = VehicleState.create([5.0, -2.0], np.pi / 2, np.zeros(model.n_components))
    corners = viz.vehicle_footprint(model, state)
    mean = np.asarray(model.mean)
    length = mean[:, 0].max() - mean[:, 0].min()
    width = mean[:, 1].max() - mean[:, 1].min()
    # heading pi/2: the length runs along y_G, the width along x_G
    np.testing.assert_allclose(np.ptp(corners[:, 1]), length, atol=1e-5)
    np.testing.assert_allclose(np.ptp(corners[:, 0]), width, atol=1e-5)


def test_pngs_written(model, tmp_path):
    class Grid:
        rho = np.random.default_rng(0).uniform(size=(40, 30))
        known = rho > 0.2
        origin = np.array([0.0, -4.0])
        cell_size = np.array(0.25)

    state = VehicleState.create([5.0, 0.0], 0.0, np.zeros(model.n_components))
    viz.birds_eye(
        tmp_path / "bev.png", np.zeros((10, 3)), Grid(), [viz.vehicle_footprint(model, state)]
    )
    viz.view_3d(
        tmp_path / "3d.png",
        np.random.default_rng(1).normal(size=(100, 3)) + [0, 0, 10],
        [(viz.model_keypoints_camera(model, FRAME, state), np.asarray(model.faces))],
    )
    for name in ("bev.png", "3d.png"):
        assert read_image(tmp_path / name).shape[0] > 100
