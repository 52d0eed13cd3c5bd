"""Orientation prior: peaks at the most likely viewpoint."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.energy.scenes import make_scene
from vehrecon_jax.energy.viewpoint import viewpoint_prior
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.state import VehicleState
from vehrecon_jax.testing.models import box_model

MODEL = box_model()
OBS, STATE = make_scene(MODEL, seed=0)
HEADINGS = jnp.linspace(-np.pi, np.pi, 1441)[:-1]


@jax.jit
def _energies_over_headings(obs, translation):
    states = VehicleState(
        jnp.broadcast_to(translation, (HEADINGS.shape[0], 2)),
        HEADINGS,
        jnp.zeros((HEADINGS.shape[0], 3)),
    )
    return jax.vmap(viewpoint_prior, in_axes=(0, None))(states, obs)


@settings(max_examples=20)
@given(st.integers(0, 2**31 - 1), st.sampled_from([8, 36, 360]))
def test_peaks_at_the_most_likely_viewpoint(seed, n_bins):
    rng = np.random.default_rng(seed)
    probs = rng.dirichlet(np.ones(n_bins))
    mode_bin = int(np.argmax(probs))
    mode = (mode_bin + 0.5) * 2 * np.pi / n_bins
    obs = dataclasses.replace(
        OBS, viewpoint_probs=jnp.asarray(probs, jnp.float32), viewpoint_mode=jnp.float32(mode)
    )
    translation = jnp.asarray(rng.uniform([3, -10], [40, 10]), jnp.float32)
    energies = np.asarray(_energies_over_headings(obs, translation))
    best = HEADINGS[int(np.argmin(energies))]
    vartheta = float(viewpoint_azimuth(translation, best))
    assert abs((vartheta - mode + np.pi) % (2 * np.pi) - np.pi) <= 2 * np.pi / 1440 + 1e-5
    assert energies.min() == pytest.approx(-np.log(probs[mode_bin]), rel=1e-4)


def test_opposite_viewpoint_is_finite_and_penalised():
    obs = dataclasses.replace(OBS, viewpoint_mode=jnp.float32(0.0))
    translation = jnp.array([10.0, 0.0])
    # vartheta = pi + 0 - theta = pi (opposite of the mode 0) for theta = 0
    opposite = VehicleState.create(translation, 0.0, jnp.zeros(3))
    value, grad = jax.value_and_grad(viewpoint_prior)(opposite, obs)
    assert np.isfinite(float(value)) and value > -np.log(1e-6) - 1
    assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(grad))
