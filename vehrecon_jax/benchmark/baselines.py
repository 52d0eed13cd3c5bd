"""The peers each speed-up is a ratio against, run on the same inputs as the energies.

- ``numpy_reference``: the energies' independent NumPy float64 reference of every term
  (:mod:`vehrecon_jax.testing.reference`: plain loops, Ericson's closest point), the same module
  the tests use as their oracle.
- ``trimesh_3d``: the 3D term with ``trimesh.proximity.closest_point`` for the distances (one
  ``Trimesh`` of ``M(gamma)`` per particle, since every particle has its own shape, which also
  rebuilds trimesh's R-tree), the Huber loss in NumPy.
- ``jax_broadcast_3d``: the 3D term in plain JAX without the structure of
  :mod:`vehrecon_jax.geometry.triangle` (scan over faces with a packed running minimum): the same
  exact point-triangle formula evaluated on the whole (particles, P, F) broadcast, then the
  minimum over faces. Its temporaries grow with particles x P x F, so it is run on a smaller
  particle batch that fits memory (the batch is recorded).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.point_to_mesh import huber_from_squared
from vehrecon_jax.geometry.ground import camera_to_vehicle
from vehrecon_jax.geometry.triangle import point_triangle_distance_sq, triangle_constants
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState


def load_numpy_reference():
    """The energies' NumPy float64 reference module (:mod:`vehrecon_jax.testing.reference`)."""
    from vehrecon_jax.testing import reference

    return reference


def particle(states: VehicleState, index: int) -> VehicleState:
    """Particle ``index`` of a batch, as NumPy arrays."""
    return VehicleState(*(np.asarray(field[index]) for field in states))


def numpy_reference_term(name: str, state: VehicleState, obs: Observation, model, cfg) -> float:
    """The NumPy float64 reference value of term ``name`` for one state."""
    reference = load_numpy_reference()
    return float(reference.term_value(name, state, obs, model, cfg.sigma_model_m))


def _camera_to_vehicle_np(obs: Observation, translation, heading, points_c) -> np.ndarray:
    rotation = np.asarray(obs.ground.rotation, np.float64)
    origin = np.asarray(obs.ground.origin, np.float64)
    ground = (np.asarray(points_c, np.float64) - origin) @ rotation
    dx, dy = ground[:, 0] - translation[0], ground[:, 1] - translation[1]
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * dx + s * dy, -s * dx + c * dy, ground[:, 2]], axis=1)


def trimesh_3d(state: VehicleState, obs: Observation, model: ShapeModel) -> float:
    """E_3D of one state with trimesh's closest points (float64, NumPy Huber)."""
    import trimesh

    translation = np.asarray(state.translation, np.float64)
    heading = float(state.heading)
    gamma = np.asarray(state.shape, np.float64)
    mask = np.asarray(obs.point_mask)
    points_v = _camera_to_vehicle_np(obs, translation, heading, np.asarray(obs.points)[mask])
    vertices = np.asarray(model.mean, np.float64) + np.tensordot(
        gamma, np.asarray(model.basis, np.float64), axes=(0, 0)
    )
    mesh = trimesh.Trimesh(vertices, np.asarray(model.faces), process=False)
    _, distance, _ = trimesh.proximity.closest_point(mesh, points_v)
    sigma = np.asarray(obs.point_sigma, np.float64)[mask]
    huber = np.where(distance <= sigma, distance**2, 2 * sigma * distance - sigma**2)
    return float(np.mean(huber / (2 * sigma**2))) if mask.any() else 0.0


def jax_broadcast_3d(state: VehicleState, obs: Observation, model: ShapeModel, cfg=None):
    """E_3D as a plain (P, F) broadcast of the exact distance and a minimum over faces."""
    del cfg
    tri = triangle_constants(synthesize(model, state.shape)[model.faces])
    points = camera_to_vehicle(obs.ground, state.translation, state.heading, obs.points)
    distance_sq = jnp.min(point_triangle_distance_sq(points[:, None, :], tri), axis=1)  # (P,)
    sigma = obs.point_sigma
    per_point = huber_from_squared(distance_sq, sigma) / (2.0 * sigma**2)
    n_valid = jnp.sum(obs.point_mask)
    total = jnp.sum(jnp.where(obs.point_mask, per_point, 0.0))
    return jnp.where(n_valid > 0, total / jnp.maximum(n_valid, 1), 0.0)
