"""The peers each speed-up is a ratio against, run on the same inputs as the energies.

- ``numpy_reference``: the energies' independent NumPy float64 reference of every term
  (:mod:`vehrecon_jax.testing.reference`: plain loops, Ericson's closest point), the same module
  the tests use as their oracle.
- ``trimesh_3d``: the 3D term with ``trimesh.proximity.closest_point`` for the distances (one
  ``Trimesh`` of ``M(gamma)`` per particle, since every particle has its own shape, which also
  rebuilds trimesh's R-tree), the Huber loss in NumPy.
- ``numpy_vectorised_3d``: the 3D term in vectorised NumPy (float32, as the JAX term): Ericson's
  closest point on a triangle over the whole (P, F) array of point-face pairs, region by region
  with ``np.where``, then the minimum over faces and the Huber loss; one particle per call.
  Written apart from both the JAX term and the loop reference (a third formulation).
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


def _huber_mean(distance: np.ndarray, sigma: np.ndarray) -> float:
    """E_3D from the points' distances: mean of Huber(d; sigma) / (2 sigma^2); 0 without points."""
    if distance.size == 0:
        return 0.0
    huber = np.where(distance <= sigma, distance**2, 2 * sigma * distance - sigma**2)
    return float(np.mean(huber / (2 * sigma**2)))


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
    return _huber_mean(distance, np.asarray(obs.point_sigma, np.float64)[mask])


def closest_point_distance_sq(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Squared distance of every point (P, 3) to every triangle (F, 3, 3): (P, F).

    Ericson, Real-Time Collision Detection, 5.1.5, over arrays: the closest point is
    ``a + v (b - a) + w (c - a)`` with ``(v, w)`` from the Voronoi region of the triangle the
    point projects into (vertex, edge or face), the regions tested in Ericson's order (the first
    that holds wins, hence the reversed ``np.where`` chain).
    """
    a, b, c = (triangles[None, :, k, :] for k in range(3))
    p = points[:, None, :]
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c

    def dot(x, y):
        return np.einsum("pfk,pfk->pf", x, np.broadcast_to(y, x.shape))

    d1, d2 = dot(ap, ab), dot(ap, ac)
    d3, d4 = dot(bp, ab), dot(bp, ac)
    d5, d6 = dot(cp, ab), dot(cp, ac)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        total = va + vb + vc
        v, w = vb / total, vc / total  # inside the face
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        t_ac = d2 / (d2 - d6)
        t_ab = d1 / (d1 - d3)
    one, zero = np.ones_like(d1), np.zeros_like(d1)
    regions = [  # (condition, v, w), Ericson's order
        ((d1 <= 0) & (d2 <= 0), zero, zero),  # vertex a
        ((d3 >= 0) & (d4 <= d3), one, zero),  # vertex b
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, zero),  # edge ab
        ((d6 >= 0) & (d5 <= d6), zero, one),  # vertex c
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, t_ac),  # edge ac
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 1 - t_bc, t_bc),  # edge bc
    ]
    for condition, region_v, region_w in reversed(regions):
        v = np.where(condition, region_v, v)
        w = np.where(condition, region_w, w)
    offset = ap - v[..., None] * ab - w[..., None] * ac
    return np.einsum("pfk,pfk->pf", offset, offset)


def numpy_vectorised_3d(
    state: VehicleState, obs: Observation, model: ShapeModel, dtype=np.float32
) -> float:
    """E_3D of one state in vectorised NumPy (:func:`closest_point_distance_sq`, Huber, mean)."""
    translation = np.asarray(state.translation, np.float64)
    mask = np.asarray(obs.point_mask)
    if not mask.any():
        return 0.0
    points_v = _camera_to_vehicle_np(
        obs, translation, float(state.heading), np.asarray(obs.points)[mask]
    ).astype(dtype)
    vertices = np.asarray(model.mean, np.float64) + np.tensordot(
        np.asarray(state.shape, np.float64), np.asarray(model.basis, np.float64), axes=(0, 0)
    )
    triangles = vertices[np.asarray(model.faces)].astype(dtype)
    distance = np.sqrt(closest_point_distance_sq(points_v, triangles).min(axis=1))
    return _huber_mean(distance, np.asarray(obs.point_sigma, dtype)[mask])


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
