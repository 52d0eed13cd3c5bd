"""Gradient refinement of seeds: Adam and L-BFGS descend, never worsen, survive NaN gradients."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.inference.refine import refine_seeds
from vehrecon_jax.state import VehicleState

TARGET = (jnp.array([8.0, 1.0]), jnp.float32(0.4), jnp.array([0.3, -0.2, 0.1]))


def smooth(state, obs):
    t, heading, shape = obs
    return (
        jnp.sum((state.translation - t) ** 2)
        + 2 * (1 - jnp.cos(state.heading - heading))
        + 0.5 * jnp.sum((state.shape - shape) ** 2)
    )


def with_visibility(state, obs):
    """The smooth energy plus a term switched by a look-up on the viewpoint degree, like the
    keypoint visibility table: piecewise constant in theta, no derivative."""
    degree = jnp.floor(jnp.degrees(state.heading) % 360).astype(jnp.int32)
    table = jnp.where(jnp.arange(360) % 20 < 10, 0.0, 0.3)
    return smooth(state, obs) + table[degree]


def nan_gradient(state, obs):
    """sqrt at its kink: NaN gradient at t = target exactly; the value is fine."""
    t, _, _ = obs
    return smooth(state, obs) + jnp.sqrt(jnp.sum((state.translation - t) ** 2))


def seeds(n=4):
    key = jax.random.key(0)
    k1, k2, k3 = jax.random.split(key, 3)
    return VehicleState(
        TARGET[0] + 0.5 * jax.random.normal(k1, (n, 2)),
        TARGET[1] + 0.3 * jax.random.normal(k2, (n,)),
        TARGET[2] + 0.5 * jax.random.normal(k3, (n, 3)),
    )


refine_jit = jax.jit(refine_seeds, static_argnames=("energy_fn", "config"))


@pytest.mark.parametrize("method,steps,tolerance", [("adam", 200, 0.02), ("lbfgs", 20, 1e-3)])
def test_refinement_descends_to_the_minimum(method, steps, tolerance):
    config = dataclasses.replace(
        SMCConfig(),
        refine=True,
        refine_method=method,
        refine_steps=steps,
        refine_learning_rate=0.05,
    )
    start = seeds()
    refined, energies = refine_jit(start, smooth, TARGET, config)
    before = np.asarray(jax.vmap(lambda s: smooth(s, TARGET))(start))
    assert np.all(np.asarray(energies) < before)
    np.testing.assert_allclose(
        np.asarray(refined.translation),
        np.broadcast_to(np.asarray(TARGET[0]), (4, 2)),
        atol=tolerance,
    )
    np.testing.assert_allclose(np.asarray(refined.heading), 0.4, atol=tolerance)
    np.testing.assert_allclose(
        np.asarray(energies),
        np.asarray(jax.vmap(lambda s: smooth(s, TARGET))(refined)),
        rtol=1e-5,
        atol=1e-6,
    )


def test_refinement_with_a_visibility_switch_never_returns_a_worse_state():
    config = dataclasses.replace(
        SMCConfig(), refine=True, refine_steps=60, refine_learning_rate=0.05
    )
    start = seeds(8)
    refined, energies = refine_jit(start, with_visibility, TARGET, config)
    before = np.asarray(jax.vmap(lambda s: with_visibility(s, TARGET))(start))
    assert np.all(np.asarray(energies) <= before)
    assert np.all(np.isfinite(np.asarray(energies)))
    assert np.mean(np.asarray(energies) < before - 0.05) >= 0.5


def test_non_finite_gradients_are_zeroed():
    config = dataclasses.replace(SMCConfig(), refine=True, refine_steps=20)
    start = VehicleState(
        jnp.stack([TARGET[0], TARGET[0] + 0.3]), jnp.array([1.0, 0.2]), jnp.zeros((2, 3))
    )
    grad = jax.grad(lambda s: nan_gradient(s, TARGET))(
        jax.tree_util.tree_map(lambda x: x[0], start)
    )
    assert np.any(np.isnan(np.asarray(grad.translation)))  # the case this test is about
    refined, energies = refine_jit(start, nan_gradient, TARGET, config)
    for leaf in jax.tree_util.tree_leaves(refined):
        assert np.all(np.isfinite(np.asarray(leaf)))
    before = np.asarray(jax.vmap(lambda s: nan_gradient(s, TARGET))(start))
    assert np.all(np.asarray(energies) < before)


@pytest.mark.parametrize("k", [1, 3])
def test_refine_seeds_k_refines_the_k_lowest_seeds_and_keeps_the_rest_as_sampled(k):
    from vehrecon_jax.inference.estimate import infer_vehicle

    base = dataclasses.replace(
        SMCConfig(), n_particles=40, n_iterations=3, n_seeds=4, refine=True, refine_steps=20
    )
    start = VehicleState(TARGET[0] + 1.0, TARGET[1] + 0.5, TARGET[2] + 0.5)
    run = jax.jit(infer_vehicle, static_argnames=("energy_fn", "config"))
    key = jax.random.key(3)
    every = run(key, start, smooth, TARGET, base)
    some = run(key, start, smooth, TARGET, dataclasses.replace(base, refine_seeds=k))
    unrefined = run(key, start, smooth, TARGET, dataclasses.replace(base, refine=False))
    for got, want_refined, want_sampled in zip(
        jax.tree_util.tree_leaves(some.seeds),
        jax.tree_util.tree_leaves(every.seeds),
        jax.tree_util.tree_leaves(unrefined.seeds),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(got)[:k], np.asarray(want_refined)[:k])
        np.testing.assert_array_equal(np.asarray(got)[k:], np.asarray(want_sampled)[k:])
    assert float(some.energy) <= float(unrefined.energy)
    assert float(some.energy) == float(np.min(np.asarray(some.seed_energies)))


def test_refine_seeds_outside_zero_to_n_seeds_is_refused():
    with pytest.raises(ValueError, match="refine_seeds"):
        SMCConfig(refine_seeds=11)
    with pytest.raises(ValueError, match="refine_seeds"):
        SMCConfig(refine_seeds=-1)
