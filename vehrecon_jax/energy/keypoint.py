"""Keypoint likelihood (paper, "Keypoint likelihood"; docs/conventions.md for the sign).

``E_K = (1 / 2U) sum_{i in {l, r}} sum_c delta_c log(1 - H_i^c(u_i^c))``

The appearance keypoints of ``M(s)`` are projected into the left and right image (``u_i^c``),
and the CNN's heatmap of keypoint ``c`` in image ``i`` is sampled there bilinearly. Every log is
<= 0, so the energy is lower (better) when the heatmaps are high at the projected keypoints.
``delta_c = 1`` when keypoint c is visible according to the look-up table, in front of the
camera, and inside the detection box in *both* images (one delta per keypoint, as printed);
``U = sum_c delta_c``, and ``U = 0`` gives ``E_K = 0``. Heatmap values are clipped to
``[0, 1 - 1e-6]`` so that a value of exactly 1 gives a large but finite energy.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vehrecon_jax.energy.heatmap import bilinear_sample, image_to_heatmap
from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.visibility import MIN_DEPTH_M, visible_keypoints
from vehrecon_jax.geometry.camera import project, project_right
from vehrecon_jax.geometry.ground import vehicle_to_camera
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState

#: Heatmap values are clipped to [0, 1 - HEATMAP_EPSILON] before log(1 - H).
HEATMAP_EPSILON = 1e-6


def inside_box(uv: jnp.ndarray, box: jnp.ndarray) -> jnp.ndarray:
    """(...) bool: image points (..., 2) inside ``box`` (u_min, v_min, u_max, v_max), inclusive."""
    return (
        (uv[..., 0] >= box[0])
        & (uv[..., 0] <= box[2])
        & (uv[..., 1] >= box[1])
        & (uv[..., 1] <= box[3])
    )


def keypoint_heatmap(state: VehicleState, obs: Observation, model: ShapeModel, cfg=None):
    """``E_K`` for one state (a scalar <= 0)."""
    del cfg  # no parameters
    keypoints_v = synthesize(model, state.shape)[model.appearance]  # (C_A, 3)
    keypoints_c = vehicle_to_camera(obs.ground, state.translation, state.heading, keypoints_v)
    uv = jnp.stack([project(obs.rig, keypoints_c), project_right(obs.rig, keypoints_c)])
    delta = (
        visible_keypoints(state, obs, model)[model.appearance]
        & (keypoints_c[:, 2] > MIN_DEPTH_M)
        & inside_box(uv[0], obs.box_left)
        & inside_box(uv[1], obs.box_right)
    )
    heatmap_shape = obs.keypoint_heatmaps.shape[-2:]
    xy = jax.vmap(image_to_heatmap, in_axes=(0, 0, None))(uv, obs.heatmap_boxes, heatmap_shape)
    sample = jax.vmap(jax.vmap(bilinear_sample))  # over images, then keypoints
    values = jnp.clip(sample(obs.keypoint_heatmaps, xy), 0.0, 1.0 - HEATMAP_EPSILON)  # (2, C_A)
    n_visible = jnp.sum(delta)
    total = jnp.sum(jnp.where(delta[None, :], jnp.log1p(-values), 0.0))
    return jnp.where(n_visible > 0, total / (2.0 * jnp.maximum(n_visible, 1)), 0.0)
