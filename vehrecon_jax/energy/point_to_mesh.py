"""3D likelihood (paper Eq. E3D): robust distance of the vehicle points to the model surface.

``E_3D = (1/P) sum_x L_H(x, M_Delta) / (2 sigma_x^2)`` with the Huber loss

``L_H = d^2`` if ``d <= sigma_x`` else ``2 sigma_x d - sigma_x^2``,

``d = d(x, M_Delta)`` the exact distance of the point to the nearest triangle of the model mesh
(:mod:`vehrecon_jax.geometry.triangle`), ``sigma_x`` the point's depth uncertainty and ``P`` the
number of valid (unpadded) points. This is ``-log p(X_v | s)`` of the paper. No points give 0.

The points are moved into the vehicle frame V (one rigid motion per point) instead of moving the
mesh into the camera frame: the mesh is then simply ``M(gamma)``, and the distance is the same
because rigid motions preserve it.
"""

from __future__ import annotations

import jax.numpy as jnp

from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.geometry.ground import camera_to_vehicle
from vehrecon_jax.geometry.triangle import point_mesh_distance_sq
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState


def huber_from_squared(distance_sq, sigma):
    """Huber loss of a distance given its square: ``d^2`` up to ``sigma``, then linear.

    Continuous with a continuous first derivative at ``d = sigma`` (both branches give
    ``sigma^2`` and slope ``2 sigma``). Taking the square as input avoids the square root, and
    its infinite derivative at 0, on the quadratic branch.
    """
    linear = distance_sq > sigma**2
    distance = jnp.sqrt(jnp.where(linear, distance_sq, sigma**2))  # sqrt only where d > sigma
    return jnp.where(linear, 2.0 * sigma * distance - sigma**2, distance_sq)


def point_to_mesh_huber(
    state: VehicleState, obs: Observation, model: ShapeModel, cfg=None
) -> jnp.ndarray:
    """``E_3D``: mean over valid points of ``L_H(x, M_Delta) / (2 sigma_x^2)`` (paper Eq. E3D)."""
    del cfg  # the 3D likelihood has no parameters beyond the observation's sigma_x
    mesh = synthesize(model, state.shape)[model.faces]  # (F, 3, 3) in V
    points = camera_to_vehicle(obs.ground, state.translation, state.heading, obs.points)
    distance_sq = point_mesh_distance_sq(points, mesh)
    sigma = obs.point_sigma
    per_point = huber_from_squared(distance_sq, sigma) / (2.0 * sigma**2)
    n_valid = jnp.sum(obs.point_mask)
    total = jnp.sum(jnp.where(obs.point_mask, per_point, 0.0))
    return jnp.where(n_valid > 0, total / jnp.maximum(n_valid, 1), 0.0)
