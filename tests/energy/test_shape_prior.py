"""Shape priors: minimum at the probability-weighted mode; mean form = one-hot at a zero mode."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.energy.scenes import make_scene
from vehrecon_jax.energy.shape_prior import shape_prior, shape_prior_mean
from vehrecon_jax.state import VehicleState
from vehrecon_jax.testing.models import box_model

MODEL = box_model()
OBS, STATE = make_scene(MODEL, seed=0)
seeds = st.integers(0, 2**31 - 1)


def _with(gamma):
    return VehicleState.create(STATE.translation, STATE.heading, gamma)


@settings(max_examples=25)
@given(seeds)
def test_minimum_at_the_probability_weighted_mode(seed):
    rng = np.random.default_rng(seed)
    probs = jnp.asarray(rng.dirichlet(np.ones(3) * 0.5), jnp.float32)
    model = dataclasses.replace(
        MODEL, type_modes=jnp.asarray(rng.normal(0, 2, (3, 3)), jnp.float32)
    )
    obs = dataclasses.replace(OBS, type_probs=probs)
    best = probs @ model.type_modes
    at_best = float(shape_prior(_with(best), obs, model))
    grad = jax.grad(lambda g: shape_prior(_with(g), obs, model))(best)
    assert np.allclose(grad, 0.0, atol=1e-5)
    for _ in range(5):
        other = best + rng.normal(0, 0.3, 3)
        assert float(shape_prior(_with(other), obs, model)) > at_best


@settings(max_examples=25)
@given(seeds, st.integers(0, 2))
def test_equals_the_mean_form_for_a_one_hot_type_at_a_zero_mode(seed, tau):
    rng = np.random.default_rng(seed)
    modes = rng.normal(0, 2, (3, 3))
    modes[tau] = 0.0
    model = dataclasses.replace(MODEL, type_modes=jnp.asarray(modes, jnp.float32))
    obs = dataclasses.replace(OBS, type_probs=jnp.eye(3, dtype=jnp.float32)[tau])
    state = _with(rng.normal(0, 2, 3))
    assert float(shape_prior(state, obs, model)) == pytest.approx(
        float(shape_prior_mean(state, obs, model)), rel=1e-6
    )


def test_mean_form_values():
    assert float(shape_prior_mean(_with([0.0, 0.0, 0.0]))) == 0.0
    assert float(shape_prior_mean(_with([1.0, 2.0, 2.0]))) == pytest.approx(9 / 6)
