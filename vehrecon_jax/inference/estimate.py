"""One vehicle's estimate: the sampler, then (optionally) gradient refinement of its seeds.

``infer_vehicle`` is the unit that :mod:`vehrecon_jax.inference.batching` vmaps over vehicles.
Without refinement the estimate is the paper's "Final result", the lowest-energy particle of the
last iteration; with ``SMCConfig.refine`` it is the lowest-energy refined seed, which is never
worse (the refinement keeps the lowest energy along each path, the seed included).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.inference.refine import refine_seeds
from vehrecon_jax.inference.smc import EnergyFn, SMCTrace, run_smc, select_seeds
from vehrecon_jax.state import VehicleState


class InferenceResult(NamedTuple):
    """What the inference reports for one vehicle.

    Attributes:
      estimate, energy: the result (refined when ``config.refine``, else ``sampled``).
      sampled, sampled_energy: the paper's result, best particle of the last iteration.
      best_particle, best_energy: the lowest energy the sampler saw in any iteration.
      seeds, seed_energies: the n_b lowest-energy particles of the last iteration, lowest first
        (after refinement when ``config.refine``, same order; with ``config.refine_seeds`` = k
        only the first k are refined, the others as sampled).
      trace: per-iteration record (:class:`~vehrecon_jax.inference.smc.SMCTrace`).
    """

    estimate: VehicleState
    energy: jnp.ndarray
    sampled: VehicleState
    sampled_energy: jnp.ndarray
    best_particle: VehicleState
    best_energy: jnp.ndarray
    seeds: VehicleState
    seed_energies: jnp.ndarray
    trace: SMCTrace


def infer_vehicle(
    key, initial_particle: VehicleState, energy_fn: EnergyFn, obs, config: SMCConfig
) -> InferenceResult:
    """Sampler (+ refinement if configured) for one vehicle; pure, jittable, deterministic."""
    final, trace = run_smc(key, initial_particle, energy_fn, obs, config)
    seeds, seed_energies = select_seeds(final.particles, final.energies, config.n_seeds)
    estimate, energy = final.population_best_particle, final.population_best_energy
    if config.refine:
        k = config.refine_seeds or config.n_seeds  # seeds come lowest first
        refined, refined_energies = refine_seeds(
            jax.tree_util.tree_map(lambda x: x[:k], seeds), energy_fn, obs, config
        )
        seeds = jax.tree_util.tree_map(lambda r, s: s.at[:k].set(r), refined, seeds)
        seed_energies = seed_energies.at[:k].set(refined_energies)
        index = jnp.argmin(seed_energies)
        refined = jax.tree_util.tree_map(lambda x: x[index], seeds)
        better = seed_energies[index] < energy
        estimate = jax.tree_util.tree_map(lambda r, s: jnp.where(better, r, s), refined, estimate)
        energy = jnp.where(better, seed_energies[index], energy)
    return InferenceResult(
        estimate=estimate,
        energy=energy,
        sampled=final.population_best_particle,
        sampled_energy=final.population_best_energy,
        best_particle=final.best_particle,
        best_energy=final.best_energy,
        seeds=seeds,
        seed_energies=seed_energies,
        trace=trace,
    )
