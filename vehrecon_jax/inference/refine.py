"""Optional gradient refinement of the sampler's final seeds (beyond the paper; off by default).

The paper only samples. Here each of the n_b final seeds may be polished by a few steps of
gradient descent on the same energy, with optax's Adam or L-BFGS (``SMCConfig.refine_method``),
all seeds at once under ``vmap``, the steps under ``lax.scan``.

The energy is piecewise smooth: keypoint and wireframe visibility switch with the viewpoint
(a look-up table indexed by the viewpoint degree). Such table look-ups have no derivative, so
``jax.grad`` differentiates the energy with the visibility of the current iterate held fixed;
after each step the visibility is looked up anew at the new iterate. Gradients that are not
finite are zeroed (``optax.zero_nans`` plus a guard for infinities). Because a step may cross a
visibility switch and land higher, the lowest energy along each path (starting point included)
is returned, so refinement never makes a seed worse. Heading is wrapped to [-pi, pi) at the end.

Measured (``experiments/smc_recovery.py --variants full --wireframes --refine``: ten scenes
generated from the shape model with exact-model wireframe heatmaps, whose E_W has a narrow
well at the true state): sampling alone puts 6/10 positions within 0.25 m of the truth, Adam
(50 steps, learning rate 0.01) on the ten seeds 8/10, seven of them within 0.08 m, and every
heading within 0.8 degrees (sampling alone: within 5.1). It costs about as much again as the
sampling (gradients through the wireframe and 3D terms).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from jax import lax

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.inference.smc import Energy, EnergyFn, wrap_heading
from vehrecon_jax.state import VehicleState


def _optimizer(config: SMCConfig) -> optax.GradientTransformation:
    if config.refine_method == "adam":
        return optax.chain(optax.zero_nans(), optax.adam(config.refine_learning_rate))
    return optax.lbfgs()


def _finite(tree):
    return jax.tree_util.tree_map(lambda g: jnp.where(jnp.isfinite(g), g, 0.0), tree)


def _sanitised(energy: Energy) -> Energy:
    def value(state):
        e = energy(state).astype(jnp.float32)
        return jnp.where(jnp.isnan(e), jnp.inf, e)

    return value


def refine_one(state: VehicleState, energy: Energy, config: SMCConfig):
    """Refines one state; returns (lowest-energy iterate, its energy)."""
    energy = _sanitised(energy)
    optimizer = _optimizer(config)
    value_and_grad = jax.value_and_grad(energy)

    def body(carry, _):
        params, opt_state, best, best_energy = carry
        value, grad = value_and_grad(params)
        grad = _finite(grad)
        better = value < best_energy
        best = jax.tree_util.tree_map(lambda p, b: jnp.where(better, p, b), params, best)
        best_energy = jnp.where(better, value, best_energy)
        if config.refine_method == "lbfgs":
            updates, opt_state = optimizer.update(
                grad, opt_state, params, value=value, grad=grad, value_fn=energy
            )
        else:
            updates, opt_state = optimizer.update(grad, opt_state, params)
        params = optax.apply_updates(params, _finite(updates))
        return (params, opt_state, best, best_energy), value

    state = VehicleState(*(jnp.asarray(x, jnp.float32) for x in state))
    carry = (state, optimizer.init(state), state, jnp.float32(jnp.inf))
    (params, _, best, best_energy), _ = lax.scan(body, carry, None, length=config.refine_steps)
    last = energy(params)
    better = last < best_energy
    best = jax.tree_util.tree_map(lambda p, b: jnp.where(better, p, b), params, best)
    best_energy = jnp.where(better, last, best_energy)
    return best._replace(heading=wrap_heading(best.heading)), best_energy


def refine_seeds(seeds: VehicleState, energy_fn: EnergyFn, obs, config: SMCConfig):
    """Refines every seed (leading axis) at once; returns (states, energies), seed order kept."""

    def energy(state):
        return energy_fn(state, obs)

    return jax.vmap(lambda s: refine_one(s, energy, config))(seeds)
