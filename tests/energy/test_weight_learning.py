"""Energy-weight learning: the ranking loss against a plain-loop reference, hand-computed cases,
its gradient against finite differences and against jax.grad, convexity, and recovery of the
weights that generated synthetic rankings."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.energy.weight_learning import (
    RankingProblem,
    bootstrap_weights,
    fit_weights,
    informative_terms,
    make_problem,
    ranking_loss,
    scale_gaps,
    truth_wins,
)


def loop_loss(u, gaps, mask, spread, l2):
    """Plain float64 loops: mean_i log(1 + sum_j exp(-u . gap_ij)) + regularisers."""
    total = 0.0
    for i in range(gaps.shape[0]):
        inner = 1.0
        for j in range(gaps.shape[1]):
            if mask[i, j]:
                inner += math.exp(-sum(u[k] * gaps[i, j, k] for k in range(len(u))))
        total += math.log(inner)
    mean_u = sum(u) / len(u)
    return (
        total / gaps.shape[0]
        + spread * sum((x - mean_u) ** 2 for x in u)
        + l2 * sum(x * x for x in u)
    )


def random_problem(seed, n=5, j=4, k=3, scale=2.0):
    rng = np.random.default_rng(seed)
    gaps = rng.normal(0, scale, (n, j, k))
    mask = rng.random((n, j)) < 0.8
    mask[:, 0] = True
    return RankingProblem(np.where(mask[..., None], gaps, 0.0), mask)


def test_hand_computed_single_pair():
    # one vehicle, one wrong state 1 higher in term 0 and 1 lower in term 1
    problem = RankingProblem(np.array([[[1.0, -1.0]]]), np.array([[True]]))
    value, grad = ranking_loss(np.array([1.0, 1.0]), problem, spread=0.0, l2=0.0)
    assert value == pytest.approx(math.log(2.0), abs=1e-15)
    # d/du log(1 + exp(-(u0 - u1))) = -sigma(-(u0-u1)) * (1, -1) = (-1/2, 1/2) at u0 = u1
    np.testing.assert_allclose(grad, [-0.5, 0.5], atol=1e-15)
    value, _ = ranking_loss(np.array([2.0, 0.0]), problem, spread=0.0, l2=0.0)
    assert value == pytest.approx(math.log1p(math.exp(-2.0)), abs=1e-15)


def test_hand_computed_regularisers():
    problem = RankingProblem(np.zeros((1, 1, 2)), np.array([[False]]))
    # no wrong state: log(1) = 0; spread (u - mean)^2 = 2 * 1^2; ridge 3^2 + 1^2
    value, grad = ranking_loss(np.array([3.0, 1.0]), problem, spread=0.5, l2=0.1)
    assert value == pytest.approx(0.5 * 2.0 + 0.1 * 10.0, abs=1e-15)
    np.testing.assert_allclose(grad, [2 * 0.5 * 1 + 2 * 0.1 * 3, -2 * 0.5 * 1 + 2 * 0.1 * 1])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), spread=st.floats(0, 1), l2=st.floats(0, 1))
def test_loss_matches_plain_loops(seed, spread, l2):
    problem = random_problem(seed)
    u = np.random.default_rng(seed + 1).uniform(0, 2, 3)
    value, _ = ranking_loss(u, problem, spread, l2)
    expected = loop_loss(u, problem.gaps, problem.mask, spread, l2)
    assert value == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_large_margins_stay_finite():
    problem = RankingProblem(np.array([[[-500.0], [400.0]]]), np.array([[True, True]]))
    value, grad = ranking_loss(np.array([2.0]), problem, 0.0, 0.0)
    # log(1 + e^1000 + e^-800) = 1000 + log(1 + e^-1000 + ...) = 1000
    assert value == pytest.approx(1000.0, rel=1e-12)
    assert np.all(np.isfinite(grad))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_gradient_matches_central_differences(seed):
    problem = random_problem(seed)
    u = np.random.default_rng(seed + 2).uniform(0.1, 2, 3)
    _, grad = ranking_loss(u, problem, 0.3, 0.05)
    step = 1e-6
    numeric = np.array(
        [
            (
                ranking_loss(u + step * e, problem, 0.3, 0.05)[0]
                - ranking_loss(u - step * e, problem, 0.3, 0.05)[0]
            )
            / (2 * step)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-8)


def test_gradient_matches_jax_autodiff():
    """Another implementation, differentiated by another library (jax.grad, float64)."""
    problem = random_problem(7, n=6, j=5, k=4)
    u = np.array([0.3, 1.2, 0.7, 2.0])

    def jax_loss(u):
        margins = -jnp.einsum("njk,k->nj", problem.gaps, u)
        margins = jnp.where(problem.mask, margins, -jnp.inf)
        stacked = jnp.concatenate([jnp.zeros((margins.shape[0], 1)), margins], axis=1)
        centred = u - u.mean()
        return (
            jnp.mean(jax.scipy.special.logsumexp(stacked, axis=1))
            + 0.2 * jnp.sum(centred**2)
            + 0.01 * jnp.sum(u**2)
        )

    with jax.enable_x64(True):
        expected_value = float(jax_loss(jnp.asarray(u, dtype=jnp.float64)))
        expected_grad = np.asarray(jax.grad(jax_loss)(jnp.asarray(u, dtype=jnp.float64)))
    value, grad = ranking_loss(u, problem, 0.2, 0.01)
    assert value == pytest.approx(expected_value, rel=1e-12)
    np.testing.assert_allclose(grad, expected_grad, rtol=1e-10, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), mix=st.floats(0, 1))
def test_loss_is_convex(seed, mix):
    problem = random_problem(seed)
    rng = np.random.default_rng(seed + 3)
    a, b = rng.uniform(0, 3, 3), rng.uniform(0, 3, 3)
    f = lambda u: ranking_loss(u, problem, 0.1, 0.01)[0]  # noqa: E731
    assert f(mix * a + (1 - mix) * b) <= mix * f(a) + (1 - mix) * f(b) + 1e-12


def test_masked_slots_do_not_count():
    problem = random_problem(3)
    garbage = problem.gaps.copy()
    garbage[~problem.mask] = (
        1e6 * np.random.default_rng(0).normal(size=(~problem.mask).sum())[:, None]
    )
    u = np.array([0.5, 1.0, 1.5])
    assert ranking_loss(u, problem)[0] == ranking_loss(u, RankingProblem(garbage, problem.mask))[0]


def test_make_problem_gaps_and_checks():
    truth = np.array([[1.0, 2.0]])
    wrong = np.array([[[3.0, 1.0], [9.0, 9.0]]])
    problem = make_problem(truth, wrong, [[True, False]])
    np.testing.assert_array_equal(problem.gaps, [[[2.0, -1.0], [0.0, 0.0]]])
    with pytest.raises(ValueError, match="do not agree"):
        make_problem(truth, wrong[..., :1], [[True, False]])
    with pytest.raises(ValueError, match="NaN"):
        make_problem(truth, np.full((1, 2, 2), np.nan), [[True, False]])


def synthetic_rankings(true_weights, n_vehicles, n_states, temperature, seed):
    """Vehicles whose true state is drawn from softmax(-temperature * w . f) over random states:
    the generative model of the ranking loss, whose maximum-likelihood u is temperature * w."""
    rng = np.random.default_rng(seed)
    k = len(true_weights)
    scales = np.array([1.0, 10.0, 0.1, 3.0])[:k]  # terms of different units
    features = rng.normal(0, 1, (n_vehicles, n_states, k)) * scales
    energy = np.einsum("njk,k->nj", features, np.asarray(true_weights) / scales)
    logits = -temperature * energy
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    chosen = np.array([rng.choice(n_states, p=row) for row in p])
    truth = features[np.arange(n_vehicles), chosen]
    others = np.stack([np.delete(features[i], chosen[i], axis=0) for i in range(n_vehicles)])
    return make_problem(truth, others, np.ones(others.shape[:2], dtype=bool)), scales


def test_fit_recovers_generating_weights():
    true_weights = np.array([2.0, 0.5, 1.2, 0.3])  # mean 1
    problem, scales = synthetic_rankings(true_weights, 3000, 8, 2.0, seed=11)
    fit = fit_weights(problem, spread=0.0, l2=0.0)
    assert fit.converged
    # the generator's weights are per unit of each term: w_k / scale_k
    learned = fit.weights * scales
    learned = len(learned) * learned / learned.sum()
    np.testing.assert_allclose(learned, true_weights, rtol=0.15)
    assert fit.temperature > 0
    assert fit.weights.mean() == pytest.approx(1.0)


def test_fit_is_positive_and_holds_uninformative_terms_at_one():
    problem = random_problem(5, n=40, j=6, k=3)
    gaps = problem.gaps.copy()
    gaps[..., 1] = 0.0  # e.g. the shape prior when every state shares the shape
    # term 2 prefers the wrong states: its unconstrained weight would be negative
    gaps[..., 2] = -np.abs(gaps[..., 2])
    gaps[..., 0] = np.abs(gaps[..., 0]) + 0.1
    problem = RankingProblem(np.where(problem.mask[..., None], gaps, 0.0), problem.mask)
    np.testing.assert_array_equal(informative_terms(problem), [True, False, True])
    fit = fit_weights(problem)
    assert fit.weights[1] == 1.0
    assert np.all(fit.weights >= 0)
    assert fit.weights[2] < 1e-6
    assert fit.weights[[0, 2]].mean() == pytest.approx(1.0)
    assert np.all(truth_wins(problem, fit.weights))


def test_fit_refuses_empty_problems():
    with pytest.raises(ValueError, match="no wrong states"):
        fit_weights(RankingProblem(np.zeros((2, 1, 3)), np.zeros((2, 1), dtype=bool)))
    with pytest.raises(ValueError, match="zero gaps"):
        fit_weights(RankingProblem(np.zeros((2, 1, 3)), np.ones((2, 1), dtype=bool)))


def test_truth_wins_by_hand():
    problem = RankingProblem(
        np.array([[[1.0, 0.0], [0.0, 1.0]], [[1.0, -2.0], [0.0, 0.0]]]),
        np.array([[True, True], [True, False]]),
    )
    np.testing.assert_array_equal(truth_wins(problem, [1.0, 1.0]), [True, False])
    np.testing.assert_array_equal(truth_wins(problem, [3.0, 1.0]), [True, True])


def test_scale_gaps_is_the_median_absolute_gap():
    problem = RankingProblem(
        np.array([[[1.0, 0.0], [-3.0, 0.0], [5.0, 0.0]]]), np.array([[True, True, False]])
    )
    np.testing.assert_allclose(scale_gaps(problem), [2.0, 1.0])


def test_bootstrap_by_groups_and_reproducible():
    problem, _ = synthetic_rankings(np.array([1.5, 0.5]), 200, 5, 2.0, seed=2)
    groups = np.repeat(np.arange(100), 2)  # every vehicle seen twice
    a = bootstrap_weights(problem, 10, seed=4, groups=groups)
    b = bootstrap_weights(problem, 10, seed=4, groups=groups)
    assert a.shape == (10, 2)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a.mean(axis=1), 1.0)
    assert np.std(a[:, 0]) > 0
