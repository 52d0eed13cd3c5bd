"""3D likelihood: Huber loss, exact fit, rigid-motion invariance."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.energy.scenes import jitted, make_scene, perturb
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy.point_to_mesh import huber_from_squared, point_to_mesh_huber
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.testing.models import box_model

CFG = EnergyConfig()
MODEL = box_model()
energy = jitted(point_to_mesh_huber)


def huber_of_distance(d, sigma):
    return huber_from_squared(d**2, sigma)


@settings(max_examples=20)
@given(st.floats(0.01, 5.0))
def test_huber_is_continuous_with_continuous_derivative_at_sigma(sigma):
    with jax.enable_x64(True):
        sigma = jnp.float64(sigma)
        h = 1e-7 * sigma
        below, above = huber_of_distance(sigma - h, sigma), huber_of_distance(sigma + h, sigma)
        assert float(above - below) == pytest.approx(float(2 * sigma * 2 * h), rel=1e-4)
        slope = jax.grad(huber_of_distance)
        assert float(slope(sigma - h, sigma)) == pytest.approx(float(2 * sigma), rel=1e-5)
        assert float(slope(sigma + h, sigma)) == pytest.approx(float(2 * sigma), rel=1e-5)
        assert float(huber_of_distance(sigma, sigma)) == pytest.approx(float(sigma**2))


def test_huber_is_quadratic_then_linear():
    d = jnp.array([0.0, 0.5, 1.0, 3.0])
    assert np.allclose(huber_of_distance(d, 1.0), [0.0, 0.25, 1.0, 5.0])
    assert np.isfinite(jax.grad(lambda x: huber_of_distance(x, 1.0))(0.0))


@pytest.mark.parametrize(
    ("d", "sigma", "expected"),
    [
        # by hand: d^2 while d <= sigma, else 2 sigma d - sigma^2
        (0.2, 0.3, 0.04),  # inside: 0.2^2
        (1.0, 0.3, 0.51),  # far beyond: 2 * 0.3 * 1.0 - 0.09 (the square would be 1.0)
        (5.0, 0.3, 2.91),  # 2 * 0.3 * 5 - 0.09
        (1.5, 2.0, 2.25),  # d^2 = 2.25 lies between sigma = 2 and sigma^2 = 4: still quadratic
        (3.0, 2.0, 8.0),  # 2 * 2 * 3 - 4 (the square would be 9)
    ],
)
def test_huber_by_hand_with_sigma_other_than_one(d, sigma, expected):
    assert float(huber_of_distance(d, sigma)) == pytest.approx(expected, rel=1e-6)


def test_zero_for_points_sampled_on_the_surface_at_the_true_state():
    obs, state = make_scene(MODEL, seed=4, noise=0.0)
    assert float(energy(state, obs, MODEL, CFG)) < 1e-4  # float32 rounding of ~1e-3 sigma
    assert float(energy(perturb(state, 1), obs, MODEL, CFG)) > 0.1


@settings(max_examples=8)
@given(st.integers(0, 2**31 - 1))
def test_invariant_to_a_rigid_motion_of_points_and_ground_frame(seed):
    rng = np.random.default_rng(seed)
    obs, state = make_scene(MODEL, seed=seed % 5)
    state = perturb(state, seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))  # a rotation
    shift = rng.normal(0, 5, 3)
    rot = np.asarray(obs.ground.rotation, np.float64)
    moved = dataclasses.replace(
        obs,
        points=jnp.asarray(np.asarray(obs.points) @ q.T + shift, jnp.float32),
        ground=GroundFrame(
            jnp.asarray(q @ rot, jnp.float32),
            jnp.asarray(q @ np.asarray(obs.ground.origin) + shift, jnp.float32),
        ),
    )
    assert float(energy(state, moved, MODEL, CFG)) == pytest.approx(
        float(energy(state, obs, MODEL, CFG)), rel=1e-3, abs=1e-5
    )


def test_mean_over_valid_points_ignores_padding():
    obs, state = make_scene(MODEL, seed=2)
    far = obs.points.at[-1].set(jnp.array([100.0, 0.0, 5.0]))  # a padding row, masked
    assert not bool(obs.point_mask[-1])
    value = float(energy(state, dataclasses.replace(obs, points=far), MODEL, CFG))
    assert value == pytest.approx(float(energy(state, obs, MODEL, CFG)))
