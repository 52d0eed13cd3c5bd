"""Keypoint likelihood: bounds, support by heatmaps at the projected keypoints, delta."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from tests.energy.models import box_model
from tests.energy.scenes import jitted, jitted_value_and_grad, make_scene, perturb
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy.heatmap import bilinear_sample, image_to_heatmap
from vehrecon_jax.energy.keypoint import HEATMAP_EPSILON, keypoint_heatmap
from vehrecon_jax.geometry.camera import project, project_right
from vehrecon_jax.geometry.ground import vehicle_to_camera
from vehrecon_jax.shape.model import synthesize

CFG = EnergyConfig()
MODEL = box_model()
energy = jitted(keypoint_heatmap)


def blobs_at_projections(obs, state, model, size=12, width=1.5):
    """Heatmaps (2, C_A, size, size) with a Gaussian blob of peak 0.95 at each projection."""
    kps = synthesize(model, state.shape)[model.appearance]
    kps_c = vehicle_to_camera(obs.ground, state.translation, state.heading, kps)
    grid = jnp.stack(jnp.meshgrid(jnp.arange(size), jnp.arange(size), indexing="xy"), -1)
    maps = []
    for i, uv in enumerate((project(obs.rig, kps_c), project_right(obs.rig, kps_c))):
        xy = image_to_heatmap(uv, obs.heatmap_boxes[i], (size, size))
        d_sq = jnp.sum((grid[None] - xy[:, None, None, :]) ** 2, axis=-1)
        maps.append(0.95 * jnp.exp(-d_sq / (2 * width**2)))
    return jnp.stack(maps)


def test_bilinear_sampling_hits_pixel_centres_and_interpolates():
    heatmap = jnp.arange(12.0).reshape(3, 4)
    assert float(bilinear_sample(heatmap, jnp.array([2.0, 1.0]))) == 6.0
    assert float(bilinear_sample(heatmap, jnp.array([2.5, 1.0]))) == 6.5
    assert float(bilinear_sample(heatmap, jnp.array([2.0, 1.5]))) == 8.0
    assert float(bilinear_sample(heatmap, jnp.array([-5.0, 1.0]))) == 0.0  # outside: no evidence


def test_heatmaps_peaking_at_the_true_keypoints_favour_the_true_state():
    obs, state = make_scene(MODEL, seed=6)
    obs = dataclasses.replace(obs, keypoint_heatmaps=blobs_at_projections(obs, state, MODEL))
    at_truth = float(energy(state, obs, MODEL, CFG))
    assert at_truth < np.log(1 - 0.75)  # every visible keypoint sits on a blob (peak 0.95)
    for seed in range(5):
        assert float(energy(perturb(state, seed), obs, MODEL, CFG)) > at_truth


def test_bounds_over_random_states():
    obs, state = make_scene(MODEL, seed=8)
    for seed in range(8):
        value = float(energy(perturb(state, seed, 2.0), obs, MODEL, CFG))
        assert np.log(HEATMAP_EPSILON) - 1e-4 <= value <= 0.0


def test_keypoints_must_lie_in_both_boxes():
    obs, state = make_scene(MODEL, seed=6)
    assert float(energy(state, obs, MODEL, CFG)) < 0.0
    elsewhere = jnp.array([0.0, 0.0, 10.0, 10.0])
    assert float(energy(state, dataclasses.replace(obs, box_right=elsewhere), MODEL, CFG)) == 0.0
    assert float(energy(state, dataclasses.replace(obs, box_left=elsewhere), MODEL, CFG)) == 0.0


def test_gradient_moves_keypoints_towards_the_blobs():
    obs, state = make_scene(MODEL, seed=6)
    obs = dataclasses.replace(obs, keypoint_heatmaps=blobs_at_projections(obs, state, MODEL))
    shifted = state._replace(translation=state.translation + jnp.array([0.15, 0.0]))
    value, grad = jitted_value_and_grad(keypoint_heatmap)(shifted, obs, MODEL, CFG)
    step = shifted._replace(translation=shifted.translation - 0.02 * grad.translation)
    assert float(energy(step, obs, MODEL, CFG)) < float(value)
    assert float(jnp.linalg.norm(grad.translation)) > 0
