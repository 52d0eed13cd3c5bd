"""Position prior from the free-space grid map (paper Eq. Efree; docs/conventions.md for the sign).

``E_P = -(lambda_Phi / A_B) sum_g log(1 - rho_g) o(M_B, Phi_g)``  (>= 0)

``M_B`` is the model's minimum enclosing box on the ground plane: the axis-aligned extent of the
keypoints of ``M(gamma)`` in the vehicle frame, placed by ``(t, theta)``; ``A_B`` its area;
``o`` the exact overlap area of that rectangle with grid cell ``Phi_g``
(:func:`vehrecon_jax.geometry.polygon.grid_overlaps`). Unknown cells have ``rho = 0`` (no
penalty); ``rho`` is clipped to ``1 - 1e-6`` so that certain free space gives a large, finite
penalty. Only the observation's fixed window of cells is summed; the rest of the plane counts as
unknown. ``lambda_Phi = min(1, l_Phi / sigma_x)`` down-weights the prior where the stereo points
that built the map are uncertain: ``sigma_x`` is the depth uncertainty
(:func:`vehrecon_jax.geometry.camera.depth_sigma`, 1 px of disparity) at the depth of the
vehicle's origin.
"""

from __future__ import annotations

import jax.numpy as jnp

from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.visibility import MIN_DEPTH_M
from vehrecon_jax.geometry.camera import depth_sigma
from vehrecon_jax.geometry.ground import vehicle_to_camera, vehicle_to_ground
from vehrecon_jax.geometry.polygon import grid_overlaps
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState

#: rho is clipped to [0, 1 - RHO_EPSILON] before log(1 - rho).
RHO_EPSILON = 1e-6


def ground_box(state: VehicleState, model: ShapeModel):
    """Corners (4, 2) in G, counter-clockwise, and area of the model's box on the ground plane."""
    keypoints = synthesize(model, state.shape)
    lo, hi = jnp.min(keypoints[:, :2], axis=0), jnp.max(keypoints[:, :2], axis=0)
    corners_v = jnp.stack(
        [
            jnp.stack([lo[0], lo[1], 0.0]),
            jnp.stack([hi[0], lo[1], 0.0]),
            jnp.stack([hi[0], hi[1], 0.0]),
            jnp.stack([lo[0], hi[1], 0.0]),
        ]
    )
    corners_g = vehicle_to_ground(state.translation, state.heading, corners_v)[:, :2]
    return corners_g, jnp.prod(hi - lo)


def freespace_weight(state: VehicleState, obs: Observation) -> jnp.ndarray:
    """``lambda_Phi = min(1, l_Phi / sigma_x)`` at the depth of the vehicle's origin."""
    origin_c = vehicle_to_camera(obs.ground, state.translation, state.heading, jnp.zeros(3))
    sigma = depth_sigma(obs.rig, jnp.maximum(origin_c[2], MIN_DEPTH_M))
    return jnp.minimum(1.0, obs.freespace_cell_size / sigma)


def freespace_overlap(state: VehicleState, obs: Observation, model: ShapeModel, cfg=None):
    """``E_P`` for one state (a scalar >= 0)."""
    del cfg  # no parameters
    box, area = ground_box(state, model)
    overlaps = grid_overlaps(
        box, obs.freespace_origin, obs.freespace_cell_size, obs.freespace_rho.shape
    )
    rho = jnp.where(obs.freespace_unknown, 0.0, jnp.clip(obs.freespace_rho, 0.0, 1 - RHO_EPSILON))
    weighted = jnp.sum(jnp.log1p(-rho) * overlaps)
    safe_area = jnp.where(area > 0, area, 1.0)
    return jnp.where(area > 0, -freespace_weight(state, obs) * weighted / safe_area, 0.0)
