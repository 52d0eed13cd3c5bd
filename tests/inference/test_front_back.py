"""The front/back check: the turned twin is theta + pi wrapped, and it replaces an estimate
exactly when its total energy is strictly lower (hand-made energies, no sampler)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.inference.estimate import InferenceResult
from vehrecon_jax.inference.front_back import turn_if_lower, turned_front_to_back
from vehrecon_jax.state import VehicleState


def _states(headings) -> VehicleState:
    n = len(headings)
    return VehicleState(
        translation=np.arange(2 * n, dtype=np.float32).reshape(n, 2),
        heading=np.asarray(headings, dtype=np.float32),
        shape=np.ones((n, 3), np.float32),
    )


def _result(states: VehicleState, energy) -> InferenceResult:
    energy = np.asarray(energy, np.float32)
    return InferenceResult(states, energy, states, energy, states, energy, states, energy, None)


@settings(deadline=None, max_examples=50)
@given(st.lists(st.floats(-3.140625, 3.140625, width=32), min_size=1, max_size=6))
def test_turned_twin_is_heading_plus_pi_wrapped(headings):
    states = _states(headings)
    turned = turned_front_to_back(states)
    assert turned.heading.dtype == np.float32
    assert np.all(turned.heading >= -np.pi) and np.all(turned.heading < np.pi + 1e-6)
    gap = np.mod(turned.heading.astype(np.float64) - states.heading + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(np.abs(gap), np.pi, atol=1e-5)
    np.testing.assert_array_equal(turned.translation, states.translation)
    np.testing.assert_array_equal(turned.shape, states.shape)


def test_hand_case_turns_only_the_strictly_lower_twin():
    # energy depends on the heading only: E = cos(theta) + 1 (lowest facing theta = pi)
    def terms_of(states):
        return [{"a": float(np.cos(h)), "b": 1.0} for h in np.asarray(states.heading, float)]

    def total(terms):
        return 2.0 * terms["a"] + terms["b"]  # weights 2 and 1

    states = _states([0.0, 3.0, math.pi / 2])  # cos: 1 (turn), -0.99 (keep), 0 (tie: keep)
    terms = terms_of(states)
    result = _result(states, [total(t) for t in terms])
    new, new_terms, turned = turn_if_lower(result, terms, terms_of, total)
    assert turned == [True, False, False]
    np.testing.assert_allclose(new.estimate.heading, [-np.pi, 3.0, np.pi / 2], atol=1e-6)
    np.testing.assert_allclose(new.energy, [2 * -1.0 + 1, 2 * np.cos(3.0) + 1, 1.0], atol=1e-6)
    assert new_terms[0]["a"] == float(np.cos(np.float64(np.float32(-np.pi))))
    assert new_terms[1] is terms[1]
    np.testing.assert_array_equal(new.sampled.heading, states.heading)  # the paper's result kept


def test_nothing_lower_returns_the_result_unchanged():
    states = _states([math.pi - 0.1, -math.pi + 0.2])

    def terms_of(s):
        return [{"a": float(np.cos(h))} for h in np.asarray(s.heading, float)]

    terms = terms_of(states)
    result = _result(states, [t["a"] for t in terms])
    new, new_terms, turned = turn_if_lower(result, terms, terms_of, lambda t: t["a"])
    assert new is result and turned == [False, False] and new_terms == terms
