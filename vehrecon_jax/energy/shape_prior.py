"""Shape priors: the subcategory-aware one (paper Eq. ShapePrior) and the mean-shape one
(paper Eq. ShapePriorUninformed, used by the Base and Base+K+W variants).

With ``gamma`` in standard deviations (``M(gamma) = m + sum_s gamma_s sigma_s e_s``;
docs/conventions.md) the priors read

``E_S  = (1/n_s) sum_tau Pi_T^tau sum_s (gamma_s - gamma_s^tau)^2 / 2``,
``E_S0 = (1/n_s) sum_s gamma_s^2 / 2``.

The printed equations divide by ``sigma_s^2`` (and ``(2 sigma_s)^2``) once more, which would
scale the already standardised coefficients twice; we follow the consistent form
(docs/conventions.md).
``E_S0`` is ``E_S`` for a type distribution concentrated on a mode at the mean shape. Because
``sum_tau Pi^tau = 1``, ``E_S`` is minimal at the probability-weighted mode
``sum_tau Pi^tau gamma^tau``.
"""

from __future__ import annotations

import jax.numpy as jnp

from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.state import VehicleState


def shape_prior(state: VehicleState, obs: Observation, model: ShapeModel, cfg=None):
    """``E_S``: type-probability-weighted squared deviation from the type modes (>= 0)."""
    del cfg  # no parameters
    deviation_sq = jnp.sum((state.shape[None, :] - model.type_modes) ** 2, axis=-1)  # (T,)
    return jnp.sum(obs.type_probs * deviation_sq) / (2.0 * state.shape.shape[-1])


def shape_prior_mean(
    state: VehicleState, obs: Observation = None, model: ShapeModel = None, cfg=None
):
    """``E_S0``: squared deviation from the mean shape ``gamma = 0`` (>= 0)."""
    del obs, model, cfg  # no parameters
    return jnp.sum(state.shape**2) / (2.0 * state.shape.shape[-1])
