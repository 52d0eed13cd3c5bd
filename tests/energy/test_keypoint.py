"""Keypoint likelihood: bounds, support by heatmaps at the projected keypoints, delta."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from tests.energy.scenes import jitted, jitted_value_and_grad, make_scene, perturb
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy.heatmap import (
    bilinear_sample,
    heatmap_pixel_centres,
    image_to_heatmap,
    pad_heatmaps,
)
from vehrecon_jax.energy.keypoint import HEATMAP_EPSILON, keypoint_heatmap
from vehrecon_jax.geometry.camera import project, project_right
from vehrecon_jax.geometry.ground import vehicle_to_camera
from vehrecon_jax.shape.model import synthesize
from vehrecon_jax.testing.models import box_model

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


def test_a_hand_built_blob_is_read_at_its_pixel_centre_and_nowhere_else():
    """A 10 x 20 heatmap over the image box (100, 50, 300, 150) has 10-px pixels; pixel
    (row 3, col 7) covers u in [170, 180), v in [80, 90), centre (175, 85), worked out by hand,
    not with ``image_to_heatmap``. A one-pixel (or half-pixel) shift of the mapping moves the
    reading off the blob."""
    heat = np.zeros((10, 20), np.float32)
    heat[3, 7] = 0.8
    box = jnp.array([100.0, 50.0, 300.0, 150.0])

    def read(u, v):
        xy = image_to_heatmap(jnp.array([u, v]), box, heat.shape)
        return float(bilinear_sample(jnp.asarray(heat), xy))

    assert read(175.0, 85.0) == pytest.approx(0.8)
    assert read(180.0, 85.0) == pytest.approx(0.4)  # half-way to the next pixel centre
    assert read(175.0, 90.0) == pytest.approx(0.4)
    assert read(185.0, 85.0) == pytest.approx(0.0, abs=1e-7)  # the neighbour's centre
    assert read(165.0, 85.0) == pytest.approx(0.0, abs=1e-7)
    assert read(175.0, 75.0) == pytest.approx(0.0, abs=1e-7)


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


def test_padding_keeps_pixel_centres_and_zeroes_the_margin():
    rng = np.random.default_rng(0)
    keypoint, wire = rng.uniform(0, 1, (2, 3, 5, 4)), rng.uniform(0, 1, (2, 4, 5, 4))
    boxes = np.array([[10.0, 20.0, 18.0, 30.0], [5.0, 20.0, 13.0, 30.0]])
    k2, w2, b2 = pad_heatmaps(keypoint, wire, boxes, 2)
    assert k2.shape == (2, 3, 9, 8) and w2.shape == (2, 4, 9, 8)
    np.testing.assert_array_equal(k2[:, :, 2:-2, 2:-2], keypoint)
    np.testing.assert_array_equal(w2[:, :, 2:-2, 2:-2], wire)
    assert k2.sum() == keypoint.sum() and w2.sum() == wire.sum()  # zeros around
    for i in range(2):
        inner = np.asarray(heatmap_pixel_centres(jnp.asarray(b2[i]), (9, 8)))[2:-2, 2:-2]
        np.testing.assert_allclose(inner, heatmap_pixel_centres(jnp.asarray(boxes[i]), (5, 4)))
    same = pad_heatmaps(keypoint, wire, boxes, 0)
    assert all(np.array_equal(a, b) for a, b in zip(same, (keypoint, wire, boxes), strict=True))
    with pytest.raises(ValueError, match="margin"):
        pad_heatmaps(keypoint, wire, boxes, -1)


def test_padding_leaves_the_keypoint_energy_unchanged():
    """Keypoints count only inside the detection box (delta_c), where the padded heatmaps keep
    their values, so E_K does not change (up to float32 rounding of the grown boxes)."""
    for seed in range(4):
        obs, state = make_scene(MODEL, seed=seed, heatmap_size=16)
        k2, w2, b2 = pad_heatmaps(
            obs.keypoint_heatmaps, obs.wireframe_heatmaps, obs.heatmap_boxes, 3
        )
        padded = dataclasses.replace(
            obs,
            keypoint_heatmaps=jnp.asarray(k2, jnp.float32),
            wireframe_heatmaps=jnp.asarray(w2, jnp.float32),
            heatmap_boxes=jnp.asarray(b2, jnp.float32),
        )
        for s in (state, perturb(state, seed, 0.5)):
            assert float(energy(s, padded, MODEL, CFG)) == pytest.approx(
                float(energy(s, obs, MODEL, CFG)), abs=1e-4
            )


@pytest.mark.parametrize(("heading", "seen", "hidden"), [(np.pi / 2, 8, 9), (-np.pi / 2, 9, 8)])
def test_a_self_occluded_keypoint_is_not_read(heading, seen, hidden):
    """Self-occlusion worked out by hand: the box model's keypoint 8 is a wheel centre on its left
    side (y_V = +0.9), keypoint 9 one on its right side (y_V = -0.9). A car 12 m straight ahead
    with heading +pi/2 turns its left side (y_V -> -x_G) to the camera: wheel 8 is seen, wheel
    9 hidden behind the body; heading -pi/2 the other way round. A blob on the hidden wheel's
    channel must leave E_K at 0; the same blob on the seen wheel's channel lowers it."""
    obs, state = make_scene(MODEL, seed=2, translation=(12.0, 0.0), heading=heading)
    state = state._replace(shape=jnp.zeros_like(state.shape))
    blobs = blobs_at_projections(obs, state, MODEL)
    for channel, expect_zero in ((hidden, True), (seen, False)):
        maps = jnp.zeros_like(blobs).at[:, channel].set(blobs[:, channel])
        value = float(energy(state, dataclasses.replace(obs, keypoint_heatmaps=maps), MODEL, CFG))
        if expect_zero:
            assert value == 0.0
        else:
            assert value < 0.1 * np.log(1 - 0.9)
