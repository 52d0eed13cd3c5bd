"""The total energy ``E = sum_k w_k E_k`` and the ablation variants of the paper's "Test setup".

``E`` is the negative log posterior (paper Eq. posterior) up to a constant; every term is the
negative log of one factor. The variants select terms:

=================  ==================================================================
``base``           3D likelihood + mean-shape prior E_S0
``base_s``         3D likelihood + subcategory-aware shape prior E_S
``base_s_p_o``     3D + E_S + position prior + orientation prior
``base_k_w``       3D + keypoint + wireframe likelihoods + E_S0
``full``           all likelihoods and priors (E_3D, E_K, E_W, E_P, E_O, E_S)
``full_refine``    the same energy as ``full`` (the sampler adds gradient refinement)
=================  ==================================================================

``cfg.terms`` (non-empty) overrides the variant with any subset of :data:`TERMS`. Weights come
from ``cfg.w_*`` (paper: all 1); both shape priors use ``cfg.w_shape``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import jax.numpy as jnp

from vehrecon_jax.energy.freespace import freespace_overlap
from vehrecon_jax.energy.keypoint import keypoint_heatmap
from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.point_to_mesh import point_to_mesh_huber
from vehrecon_jax.energy.shape_prior import shape_prior, shape_prior_mean
from vehrecon_jax.energy.viewpoint import viewpoint_prior
from vehrecon_jax.energy.wireframe import wireframe_bhattacharyya
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.state import VehicleState
from vehrecon_jax.variants import VARIANT_TERMS  # the variants' table (read, not defined, here)

#: Every term, by the name used in configs and reports.
TERMS = {
    "3d": point_to_mesh_huber,
    "keypoint": keypoint_heatmap,
    "wireframe": wireframe_bhattacharyya,
    "position": freespace_overlap,
    "orientation": viewpoint_prior,
    "shape": shape_prior,
    "shape_mean": shape_prior_mean,
}

#: The config field of each term's weight.
WEIGHT_FIELD = {
    "3d": "w_3d",
    "keypoint": "w_keypoint",
    "wireframe": "w_wireframe",
    "position": "w_position",
    "orientation": "w_orientation",
    "shape": "w_shape",
    "shape_mean": "w_shape",
}


def active_terms(cfg) -> tuple[str, ...]:
    """Names of the terms in the energy of ``cfg`` (its ``terms`` override, else its variant)."""
    return tuple(cfg.terms) if cfg.terms else VARIANT_TERMS[cfg.variant]


def weight(cfg, name: str) -> float:
    """Relative weight of term ``name``."""
    return getattr(cfg, WEIGHT_FIELD[name])


def weighted_sum(cfg, terms: Mapping[str, float]) -> float:
    """``sum_k w_k E_k`` of already evaluated terms (host floats, e.g. a vehicle's reported
    ``energy_terms``): the total that :func:`total_energy` computes under jit."""
    return float(sum(weight(cfg, name) * value for name, value in terms.items()))


def energy_terms(state: VehicleState, obs: Observation, model: ShapeModel, cfg) -> dict:
    """The unweighted values of the active terms, by name (for diagnostics and reports)."""
    return {name: TERMS[name](state, obs, model, cfg) for name in active_terms(cfg)}


def total_energy(state: VehicleState, obs: Observation, model: ShapeModel, cfg) -> jnp.ndarray:
    """``E(s) = sum_k w_k E_k(s)`` over the active terms; pure, jittable with ``cfg`` static."""
    values = energy_terms(state, obs, model, cfg)
    return sum(weight(cfg, name) * value for name, value in values.items())


def make_energy_fn(model: ShapeModel, cfg):
    """``energy_fn(state, obs) -> scalar`` for the sampler, with the model and config bound.

    ``cfg`` is static; ``model`` is a closed-over constant. ``vmap`` it over particles.
    """
    return functools.partial(_energy_with, model=model, cfg=cfg)


def _energy_with(state, obs, *, model, cfg):
    return total_energy(state, obs, model, cfg)
