"""Vehicle-type criteria (paper, "Test setup" and Tab. "CategoryClassResults", Fig.
"CategoryBranch").

Top-k overall accuracy
    A vehicle counts as correct when its reference type is among the k types with the highest
    scores. Ties are resolved against the prediction: the reference's rank is the number of
    *other* types scoring at least as high, so a flat distribution over T types is never correct
    for k < T (an optimistic tie rule would call it correct).

Score statistics
    The #1 score (the largest) and the ratio #2 / #1 in [0, 1] of each vehicle, whose histograms
    the paper shows.
"""

from __future__ import annotations

import numpy as np


def reference_rank(scores, reference) -> np.ndarray:
    """(N,) rank of the reference type: how many other types score >= its score (0 = top)."""
    scores = np.asarray(scores, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.int64)
    if scores.ndim != 2 or reference.shape != scores.shape[:1]:
        raise ValueError(
            f"scores must be (N, T) and reference (N,), got {scores.shape}, {reference.shape}"
        )
    if np.any((reference < 0) | (reference >= scores.shape[1])):
        raise ValueError("reference type index out of range")
    ref_score = scores[np.arange(len(scores)), reference]
    return np.sum(scores >= ref_score[:, None], axis=1) - 1


def top_k_accuracy(scores, reference, k: int) -> float | None:
    """Percent of vehicles whose reference type is among the k best-scoring types."""
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    rank = reference_rank(scores, reference)
    return None if rank.size == 0 else float(100.0 * np.mean(rank < k))


def type_accuracy_summary(scores, reference) -> dict:
    """``top1, top2, top3`` (percent) and ``n``."""
    n = int(np.asarray(reference).size)
    return {
        "top1": top_k_accuracy(scores, reference, 1),
        "top2": top_k_accuracy(scores, reference, 2),
        "top3": top_k_accuracy(scores, reference, 3),
        "n": n,
    }


def top_score_statistics(scores) -> tuple[np.ndarray, np.ndarray]:
    """(#1 score (N,), ratio #2/#1 (N,)); the ratio is 0 where the #1 score is 0."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or scores.shape[1] < 2:
        raise ValueError(f"scores must be (N, T) with T >= 2, got {scores.shape}")
    ordered = np.sort(scores, axis=1)
    first, second = ordered[:, -1], ordered[:, -2]
    ratio = np.divide(second, first, out=np.zeros_like(first), where=first > 0)
    return first, ratio
