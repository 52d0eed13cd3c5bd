"""Self-occlusion from the shape model's look-up tables (paper, "Keypoint likelihood").

The tables ``model.visibility_keypoints`` / ``visibility_edges`` are indexed
``[elevation bin, azimuth degree, item]``. A state is looked up at the nearest elevation bin and
the nearest whole degree of its viewpoint azimuth (:mod:`vehrecon_jax.geometry.viewpoint`).
The look-up is piecewise constant in the state: it has no gradient, as in the paper, where it
makes the energy discontinuous.
"""

from __future__ import annotations

import jax.numpy as jnp

from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.viewpoint import model_viewpoint
from vehrecon_jax.geometry.viewpoint import viewpoint_elevation
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.state import VehicleState

#: Points closer to the camera plane than this (metres) count as behind the camera.
MIN_DEPTH_M = 0.1


def view_bins(state: VehicleState, obs: Observation, model: ShapeModel):
    """(elevation bin, azimuth bin) of the state's viewpoint, as int32 scalars."""
    azimuth_deg = jnp.rad2deg(model_viewpoint(state.translation, state.heading))
    n_azimuth = model.visibility_keypoints.shape[1]
    azimuth_bin = jnp.round(azimuth_deg * (n_azimuth / 360.0)).astype(jnp.int32) % n_azimuth
    elevation = viewpoint_elevation(state.translation, obs.camera_height)
    elevation_bin = jnp.argmin(jnp.abs(model.elevations - elevation)).astype(jnp.int32)
    return elevation_bin, azimuth_bin


def visible_keypoints(state: VehicleState, obs: Observation, model: ShapeModel) -> jnp.ndarray:
    """(K,) bool: keypoints not self-occluded from the state's viewpoint."""
    elevation_bin, azimuth_bin = view_bins(state, obs, model)
    return model.visibility_keypoints[elevation_bin, azimuth_bin]


def visible_edges(state: VehicleState, obs: Observation, model: ShapeModel) -> jnp.ndarray:
    """(E,) bool: wireframe edges not self-occluded from the state's viewpoint."""
    elevation_bin, azimuth_bin = view_bins(state, obs, model)
    return model.visibility_edges[elevation_bin, azimuth_bin]
