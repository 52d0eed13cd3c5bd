"""Every term and its gradient stay finite in the degenerate situations of the issue."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from tests.energy.scenes import all_finite, jitted_value_and_grad, make_scene
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy import total
from vehrecon_jax.state import VehicleState
from vehrecon_jax.testing.models import box_model

CFG = EnergyConfig()
MODEL = box_model()
OBS, STATE = make_scene(MODEL, seed=11)


def _check_all_terms(state, obs, model):
    values = {}
    for name, term in total.TERMS.items():
        value, grad = jitted_value_and_grad(term)(state, obs, model, CFG)
        assert np.isfinite(float(value)), name
        assert all_finite(grad), name
        values[name] = float(value)
    return values


def test_empty_point_set():
    obs = dataclasses.replace(OBS, point_mask=jnp.zeros_like(OBS.point_mask))
    assert _check_all_terms(STATE, obs, MODEL)["3d"] == 0.0


@pytest.mark.parametrize("fill", [0.0, 1.0])
def test_heatmaps_of_exact_zero_and_one(fill):
    obs = dataclasses.replace(
        OBS,
        keypoint_heatmaps=jnp.full_like(OBS.keypoint_heatmaps, fill),
        wireframe_heatmaps=jnp.full_like(OBS.wireframe_heatmaps, fill),
    )
    values = _check_all_terms(STATE, obs, MODEL)
    if fill == 0.0:
        assert values["keypoint"] == 0.0 and values["wireframe"] == 0.0
    else:  # log(1 - clipped 1) = log(1e-6) for every visible keypoint
        assert values["keypoint"] == pytest.approx(np.log(1e-6), rel=1e-3)


def test_keypoints_projected_outside_the_image_and_boxes():
    far_left = VehicleState.create([12.0, 40.0], STATE.heading, STATE.shape)  # beyond the image
    values = _check_all_terms(far_left, OBS, MODEL)
    assert values["keypoint"] == 0.0  # nothing inside the boxes: U = 0


def test_zero_visible_keypoints_and_edges():
    hidden = dataclasses.replace(
        MODEL,
        visibility_keypoints=jnp.zeros_like(MODEL.visibility_keypoints),
        visibility_edges=jnp.zeros_like(MODEL.visibility_edges),
    )
    values = _check_all_terms(STATE, OBS, hidden)
    assert values["keypoint"] == 0.0 and values["wireframe"] == 0.0


@pytest.mark.parametrize("translation", [[-10.0, 0.5], [0.0, 0.0], [0.3, 0.1]])
def test_vehicles_behind_or_around_the_camera(translation):
    state = VehicleState.create(translation, STATE.heading, STATE.shape)
    _check_all_terms(state, OBS, MODEL)


def test_degenerate_mesh_and_points_on_its_edges_and_vertices():
    flat = dataclasses.replace(MODEL, mean=MODEL.mean.at[:, 2].set(0.0))  # all faces in a plane
    _check_all_terms(STATE, OBS, flat)
    collapsed = dataclasses.replace(MODEL, mean=jnp.zeros_like(MODEL.mean))  # one point
    _check_all_terms(STATE, OBS, collapsed)


def test_points_exactly_on_mesh_vertices_and_edges():
    from vehrecon_jax.geometry.ground import vehicle_to_camera
    from vehrecon_jax.shape.model import synthesize

    kps = synthesize(MODEL, STATE.shape)
    ends = kps[MODEL.edges]
    on_mesh_v = jnp.concatenate([kps, ends.mean(axis=1)])  # vertices, edge midpoints
    on_mesh_c = vehicle_to_camera(OBS.ground, STATE.translation, STATE.heading, on_mesh_v)
    n = on_mesh_c.shape[0]
    points = OBS.points.at[:n].set(on_mesh_c)
    mask = jnp.arange(OBS.points.shape[0]) < n
    obs = dataclasses.replace(OBS, points=points, point_mask=mask)
    values = _check_all_terms(STATE, obs, MODEL)
    assert values["3d"] < 1e-3
