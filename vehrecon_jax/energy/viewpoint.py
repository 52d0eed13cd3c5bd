"""Orientation prior from the CNN's viewpoint distribution (paper, "Orientation prior").

``E_O = -log Pi_vartheta(vartheta_M) - log((1 + cos(vartheta_CNN - vartheta_M)) / 2)``

``vartheta_M`` is the model's viewpoint azimuth (:mod:`vehrecon_jax.geometry.viewpoint`, the one
place of that convention), ``Pi_vartheta(vartheta_M)`` the probability of the bin containing it
(equal bins over [0, 2 pi)), ``vartheta_CNN`` the CNN's most likely viewpoint. The first term is
piecewise constant in theta; the second, a cosine distance, is smooth and pulls towards
``vartheta_CNN``. Both arguments of the logs are clipped below at 1e-6 (finite energy for
impossible bins and for the opposite viewpoint). The minimum is at ``vartheta_M = vartheta_CNN``
when that viewpoint lies in the most probable bin.
"""

from __future__ import annotations

import jax.numpy as jnp

from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.state import VehicleState

#: Probabilities are clipped to >= PROBABILITY_FLOOR before the log.
PROBABILITY_FLOOR = 1e-6


def model_viewpoint(translation, heading):
    """``vartheta_M`` of :func:`~vehrecon_jax.geometry.viewpoint.viewpoint_azimuth`, with a finite
    gradient also for a vehicle at the camera foot (where the ray direction is undefined and
    ``atan2(0, 0)`` has a NaN derivative): there the direction ``x_G`` is used.
    """
    at_foot = jnp.sum(translation**2, axis=-1, keepdims=True) < 1e-12
    safe = jnp.where(at_foot, jnp.array([1.0, 0.0], translation.dtype), translation)
    return viewpoint_azimuth(safe, heading)


def viewpoint_prior(state: VehicleState, obs: Observation, model: ShapeModel = None, cfg=None):
    """``E_O`` for one state (a scalar >= 0)."""
    del model, cfg  # no parameters
    vartheta = model_viewpoint(state.translation, state.heading)
    n_bins = obs.viewpoint_probs.shape[0]
    bin_index = jnp.floor(vartheta * (n_bins / (2 * jnp.pi))).astype(jnp.int32) % n_bins
    probability = jnp.maximum(obs.viewpoint_probs[bin_index], PROBABILITY_FLOOR)
    agreement = jnp.maximum((1.0 + jnp.cos(obs.viewpoint_mode - vartheta)) / 2.0, PROBABILITY_FLOOR)
    return -jnp.log(probability) - jnp.log(agreement)
