"""Top-k type accuracy and score statistics on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.eval.vehicle_type import (
    reference_rank,
    top_k_accuracy,
    top_score_statistics,
    type_accuracy_summary,
)

SCORES = np.array(
    [
        [0.6, 0.3, 0.1, 0.0],  # reference 0: rank 0
        [0.5, 0.3, 0.2, 0.0],  # reference 1: rank 1
        [0.5, 0.3, 0.2, 0.0],  # reference 2: rank 2
        [0.4, 0.3, 0.2, 0.1],  # reference 3: rank 3
    ]
)
REFERENCE = np.array([0, 1, 2, 3])


def test_top_k_by_hand():
    assert list(reference_rank(SCORES, REFERENCE)) == [0, 1, 2, 3]
    assert top_k_accuracy(SCORES, REFERENCE, 1) == 25.0
    assert top_k_accuracy(SCORES, REFERENCE, 2) == 50.0
    assert top_k_accuracy(SCORES, REFERENCE, 3) == 75.0
    assert type_accuracy_summary(SCORES, REFERENCE) == {
        "top1": 25.0,
        "top2": 50.0,
        "top3": 75.0,
        "n": 4,
    }


def test_ties_count_against_the_prediction():
    flat = np.full((1, 7), 1 / 7)
    assert top_k_accuracy(flat, [3], 1) == 0.0
    assert top_k_accuracy(flat, [3], 6) == 0.0
    assert top_k_accuracy(flat, [3], 7) == 100.0


def test_score_statistics():
    first, ratio = top_score_statistics(SCORES)
    np.testing.assert_allclose(first, [0.6, 0.5, 0.5, 0.4])
    np.testing.assert_allclose(ratio, [0.5, 0.6, 0.6, 0.75])


def test_bad_reference_is_rejected():
    with pytest.raises(ValueError, match="range"):
        top_k_accuracy(SCORES, [0, 1, 2, 4], 1)
