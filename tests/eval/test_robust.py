"""Median and MAD (k = 1.4826) on hand-computed samples."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.eval.robust import MAD_K, median, median_absolute_deviation, percent_below


def test_mad_by_hand_odd():
    # median 2; |d - 2| = 1, 0, 0, 2, 7 -> median 1 -> 1.4826
    values = [1.0, 2.0, 2.0, 4.0, 9.0]
    assert median(values) == 2.0
    assert median_absolute_deviation(values) == pytest.approx(1.4826)


def test_mad_by_hand_even():
    # median (2 + 4) / 2 = 3; |d - 3| = 2, 1, 1, 7 -> median (1 + 2) / 2 = 1.5
    values = [1.0, 2.0, 4.0, 10.0]
    assert median(values) == 3.0
    assert median_absolute_deviation(values) == pytest.approx(1.5 * 1.4826)


def test_mad_is_robust_to_one_outlier():
    assert median_absolute_deviation([1.0, 2.0, 3.0, 4.0, 1e6]) == pytest.approx(1.4826)


def test_mad_estimates_sigma_of_a_normal_sample():
    rng = np.random.default_rng(0)
    sample = rng.normal(5.0, 2.0, 200_000)
    assert median_absolute_deviation(sample) == pytest.approx(2.0, rel=0.01)


def test_empty_samples_give_none():
    assert median([]) is None
    assert median_absolute_deviation([]) is None
    assert percent_below([], 1.0) is None


def test_percent_below_is_strict():
    assert percent_below([0.25, 0.24, 0.5, 1.0], 0.25) == 25.0


@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=50), st.floats(-100, 100))
def test_mad_is_shift_invariant_and_nonnegative(values, shift):
    mad = median_absolute_deviation(values)
    assert mad >= 0
    shifted = median_absolute_deviation(np.asarray(values) + shift)
    assert shifted == pytest.approx(mad, abs=1e-6 * (1 + abs(shift) + max(map(abs, values))))
    assert MAD_K == 1.4826
