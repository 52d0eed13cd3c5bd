"""Random but plausible observations of one vehicle, for the energy tests."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.energy.observation import Observation, make_observation
from vehrecon_jax.geometry.camera import StereoRig, depth_sigma, project, project_right
from vehrecon_jax.geometry.ground import GroundFrame, GroundPlane, vehicle_to_camera
from vehrecon_jax.shape.model import synthesize
from vehrecon_jax.state import VehicleState

RIG = StereoRig(721.5, 721.5, 609.6, 172.9, 0.54, np.zeros(3))


def tilted_frame(seed: int = 0) -> GroundFrame:
    rng = np.random.default_rng(seed)
    normal = np.array([0.0, -1.0, 0.0]) + rng.normal(0, 0.03, 3)
    return GroundFrame.from_plane(GroundPlane(normal / np.linalg.norm(normal), 1.6))


def surface_samples(model, gamma, n, rng):
    """Points uniformly spread over the faces of M(gamma) (by barycentric weights), in V."""
    mesh = np.asarray(synthesize(model, jnp.asarray(gamma, jnp.float32)), np.float64)[
        np.asarray(model.faces)
    ]
    face = rng.integers(0, len(mesh), n)
    weights = rng.dirichlet(np.ones(3), n)
    return np.einsum("pk,pkd->pd", weights, mesh[face])


def make_scene(
    model,
    seed: int = 0,
    n_points: int = 60,
    heatmap_size: int = 12,
    window: int = 24,
    noise: float = 0.03,
    translation=(12.0, 1.0),
    heading=None,
) -> tuple[Observation, VehicleState]:
    """An observation of ``model`` at a random true state, and that state (float32)."""
    rng = np.random.default_rng(seed)
    frame = tilted_frame(seed)
    theta = rng.uniform(-np.pi, np.pi) if heading is None else heading
    gamma = rng.normal(0, 0.7, model.n_components)
    t = np.asarray(translation, dtype=np.float64)
    pts_v = surface_samples(model, gamma, n_points, rng) + rng.normal(0, noise, (n_points, 3))
    pts_c = np.asarray(vehicle_to_camera(frame, t, theta, pts_v))
    sigma = np.asarray(depth_sigma(RIG, pts_c[:, 2]))
    kps_c = np.asarray(
        vehicle_to_camera(frame, t, theta, synthesize(model, jnp.asarray(gamma, jnp.float32)))
    )
    boxes = []
    for uv in (np.asarray(project(RIG, kps_c)), np.asarray(project_right(RIG, kps_c))):
        lo, hi = uv.min(0), uv.max(0)
        margin = 0.05 * (hi - lo)
        boxes.append(np.concatenate([lo - margin, hi + margin]))
    c_a = int(model.appearance.shape[0])
    cell = 0.25
    obs = make_observation(
        points=pts_c,
        point_sigma=sigma,
        ground=frame,
        camera_height=1.6,
        rig=RIG,
        box_left=boxes[0],
        box_right=boxes[1],
        max_points=n_points + 8,  # some padding rows
        keypoint_heatmaps=rng.uniform(0, 1, (2, c_a, heatmap_size, heatmap_size)),
        wireframe_heatmaps=rng.uniform(0, 1, (2, 4, heatmap_size, heatmap_size)),
        freespace_rho=rng.uniform(0, 1, (window, window)),
        freespace_unknown=rng.uniform(0, 1, (window, window)) < 0.2,
        freespace_origin=t - window * cell / 2 + rng.uniform(-0.3, 0.3, 2),
        freespace_cell_size=cell,
        viewpoint_probs=rng.dirichlet(np.ones(36)),
        type_probs=rng.dirichlet(np.ones(model.type_modes.shape[0])),
        n_keypoints=c_a,
    )
    state = VehicleState.create(t, theta, gamma)
    return obs, state


def perturb(state: VehicleState, seed: int, scale: float = 1.0) -> VehicleState:
    rng = np.random.default_rng(seed)
    return VehicleState.create(
        np.asarray(state.translation) + rng.uniform(-0.5, 0.5, 2) * scale,
        float(state.heading) + rng.uniform(-0.3, 0.3) * scale,
        np.asarray(state.shape) + rng.uniform(-0.5, 0.5, state.shape.shape) * scale,
    )


def as_float64(tree):
    """Casts every floating leaf to float64 (call inside ``jax.enable_x64(True)``)."""
    return jax.tree_util.tree_map(
        lambda x: (
            jnp.asarray(x, jnp.float64)
            if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating)
            else jnp.asarray(x)
        ),
        tree,
    )


@functools.cache
def jitted(term):
    """``term`` jitted with its config static (cached, so tests share compilations)."""
    return jax.jit(term, static_argnums=3)


@functools.cache
def jitted_value_and_grad(term):
    """``(value, d value / d state)`` of ``term``, jitted with its config static."""
    return jax.jit(jax.value_and_grad(term), static_argnums=3)


def all_finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree_util.tree_leaves(tree))
