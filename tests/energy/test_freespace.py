"""Position prior: exact overlaps with the free-space cells, lambda_Phi, unknown cells."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.energy.scenes import jitted, make_scene, perturb
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy.freespace import freespace_overlap, freespace_weight, ground_box
from vehrecon_jax.testing.models import box_model

CFG = EnergyConfig()
MODEL = box_model()
OBS, STATE = make_scene(MODEL, seed=0)
energy = jitted(freespace_overlap)
seeds = st.integers(0, 2**31 - 1)


@settings(max_examples=10)
@given(seeds)
def test_box_fully_inside_one_cell_gives_that_cells_term(seed):
    rng = np.random.default_rng(seed)
    state = perturb(STATE, seed, 0.5)
    cell = 10.0  # larger than the box's diagonal
    centre = np.asarray(state.translation)
    rho = rng.uniform(0.05, 0.95, OBS.freespace_rho.shape)
    origin = centre - cell * (np.array([3, 5]) + 0.5)  # the box lies in cell (3, 5)
    obs = dataclasses.replace(
        OBS,
        freespace_rho=jnp.asarray(rho, jnp.float32),
        freespace_unknown=jnp.zeros_like(OBS.freespace_unknown),
        freespace_origin=jnp.asarray(origin, jnp.float32),
        freespace_cell_size=jnp.float32(cell),
    )
    lam = float(freespace_weight(state, obs))
    assert float(energy(state, obs, MODEL, CFG)) == pytest.approx(
        -lam * np.log(1 - rho[3, 5]), rel=1e-4
    )


@settings(max_examples=10)
@given(seeds, st.floats(0.0, 0.99))
def test_uniform_free_space_tiled_by_cells_sums_to_the_box_area(seed, rho):
    state = perturb(STATE, seed, 0.5)
    obs = dataclasses.replace(
        OBS,
        freespace_rho=jnp.full_like(OBS.freespace_rho, rho),
        freespace_unknown=jnp.zeros_like(OBS.freespace_unknown),
        freespace_origin=state.translation - 3.0,  # a 6 m window around the box
    )
    lam = float(freespace_weight(state, obs))
    assert float(energy(state, obs, MODEL, CFG)) == pytest.approx(
        -lam * np.log1p(-rho), rel=1e-4, abs=1e-6
    )


def test_unknown_cells_and_cells_outside_the_window_cost_nothing():
    unknown = dataclasses.replace(OBS, freespace_unknown=jnp.ones_like(OBS.freespace_unknown))
    assert float(energy(STATE, unknown, MODEL, CFG)) == 0.0
    away = dataclasses.replace(OBS, freespace_origin=OBS.freespace_origin + 100.0)
    assert float(energy(STATE, away, MODEL, CFG)) == 0.0


def test_certain_free_space_gives_a_large_finite_penalty():
    free = dataclasses.replace(
        OBS,
        freespace_rho=jnp.ones_like(OBS.freespace_rho),
        freespace_unknown=jnp.zeros_like(OBS.freespace_unknown),
    )
    value = float(energy(STATE, free, MODEL, CFG))
    assert np.isfinite(value) and value > 1.0


def test_lambda_is_one_near_and_cell_over_sigma_far():
    near = STATE._replace(translation=jnp.array([5.0, 0.0]))
    far = STATE._replace(translation=jnp.array([40.0, 0.0]))
    assert float(freespace_weight(near, OBS)) == 1.0
    depth = 40.0  # level-ish ground: the origin's depth is about its x_G distance
    expected = 0.25 / (depth**2 / (float(OBS.rig.fx) * float(OBS.rig.baseline)))
    assert float(freespace_weight(far, OBS)) == pytest.approx(expected, rel=0.05)


def test_ground_box_is_the_keypoint_extent():
    corners, area = ground_box(STATE._replace(heading=jnp.float32(0.0)), MODEL)
    extent = np.asarray(corners).max(0) - np.asarray(corners).min(0)
    assert np.allclose(extent, [4.0, 1.8], atol=0.5)  # the box model, stretched by gamma
    assert float(area) == pytest.approx(float(np.prod(extent)), rel=1e-5)
