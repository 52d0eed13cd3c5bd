"""The learned shape model as a pytree, and ``synthesize`` (paper Eq. ASM).

``M(gamma) = m + sum_s gamma_s sigma_s e_s``: ``basis[s] = sigma_s e_s`` is stored pre-scaled, so
gamma is in standard deviations (docs/conventions.md).

This module is the contract between shape learning (which fills it) and the energies, sampler,
renderer and CNN (which read it). Arrays are pytree leaves; names and provenance are static.
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

SIDES = ("front", "back", "left", "right")


@struct.dataclass
class ShapeModel:
    """A subcategory-aware ASM over K keypoints in the vehicle frame V (x fwd, y left, z up).

    Attributes:
      mean: (K, 3) mean keypoints m.
      basis: (S, K, 3) sigma_s e_s for the S retained components.
      sigmas: (S,) sigma_s, square roots of the PCA eigenvalues.
      faces: (F, 3) int32 triangle mesh over the keypoints (some keypoints, e.g. wheel centres,
        are in no face).
      appearance: (C_A,) int32 indices of the appearance keypoints K_A (CNN keypoint heatmaps,
        in this order).
      edges: (E, 2) int32 wireframe edges M_W.
      edge_sides: (E, 4) bool, membership of each edge in the front/back/left/right subsets.
      edge_semantic: (E,) bool, True for semantic edges, False for crease edges.
      type_modes: (T, S) gamma^tau of each vehicle type (paper Eq. ASMModeLearning).
      visibility_keypoints: (n_elev, 360, K) bool, keypoint visible from viewpoint azimuth
        degree a at elevation bin e (see :mod:`vehrecon_jax.geometry.viewpoint`).
      visibility_edges: (n_elev, 360, E) bool, the same for wireframe edges.
      elevations: (n_elev,) elevation bin centres in radians.
      type_names: static tuple of type names, in the order of ``type_modes``.
      keypoint_names: static tuple of K keypoint names.
    """

    mean: jnp.ndarray
    basis: jnp.ndarray
    sigmas: jnp.ndarray
    faces: jnp.ndarray
    appearance: jnp.ndarray
    edges: jnp.ndarray
    edge_sides: jnp.ndarray
    edge_semantic: jnp.ndarray
    type_modes: jnp.ndarray
    visibility_keypoints: jnp.ndarray
    visibility_edges: jnp.ndarray
    elevations: jnp.ndarray
    type_names: tuple[str, ...] = struct.field(pytree_node=False, default=())
    keypoint_names: tuple[str, ...] = struct.field(pytree_node=False, default=())

    @property
    def n_components(self) -> int:
        return self.basis.shape[0]


def synthesize(model: ShapeModel, gamma: jnp.ndarray) -> jnp.ndarray:
    """Keypoints (K, 3) of ``M(gamma) = m + sum_s gamma_s sigma_s e_s``; pure, jittable, linear."""
    return model.mean + jnp.tensordot(gamma, model.basis, axes=(-1, 0))
