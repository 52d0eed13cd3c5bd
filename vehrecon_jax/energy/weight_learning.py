"""Relative weights of the energy terms learned from the truth and wrong states (beyond the paper).

The paper sets every weight of ``E(s) = sum_k w_k E_k(s)`` (Eq. posterior) to 1 and names
learning them as future work. The energy is linear in ``w``: for a vehicle ``i`` with the term
values ``f_i0`` of its true state and ``f_ij`` of wrong states ``j`` (perturbed poses, front/back
flips, the sampler's own wrong estimates), the gaps ``Delta_ij = f_ij - f_i0`` (K terms) decide
which state the energy prefers. With ``u = tau w`` (``tau`` > 0 the temperature of a softmax over
the states) the loss

    L(u) = 1/N sum_i log(1 + sum_j m_ij exp(-u . Delta_ij))
           + lambda_spread sum_k (u_k - mean(u))^2 + lambda_l2 |u|^2,   u >= 0,

is the mean negative log-probability that the softmax of ``-E`` picks the truth among each
vehicle's states (``m_ij`` masks unused slots), plus a weak pull towards equal weights and a
small ridge that keeps ``u`` finite when the truth wins everywhere. :func:`fit_weights` solves it
on gaps divided by each term's typical gap (:func:`scale_gaps`), so "equal" there means every
term's typical gap counts alike, and the regularisers treat terms of different units alike.
Every part is convex in ``u``, so L-BFGS-B with the bounds ``u >= 0`` finds the global minimum.
The weights are ``w = K u / sum(u)`` and ``tau = sum(u) / K``: the sampler picks its seeds by
rank, so only the ratios of the weights matter to it; mean 1 keeps them comparable with the
paper's all-ones (and keeps the energy's scale for the gradient refinement of Full+refine).

A term whose gaps are all zero (e.g. the shape prior, when every state of a vehicle shares the
shape coefficients) carries no information on its weight: :func:`fit_weights` leaves it out and
reports it at the paper's weight 1.

Everything here is NumPy float64: the problem is tiny (a few hundred vehicles, tens of states,
six terms) and the bounds solver wants exact gradients.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

#: Default strength of the pull towards equal weights (in units of the gap scale, see
#: :func:`scale_gaps`).
DEFAULT_SPREAD = 1e-3
#: Default ridge on ``u``.
DEFAULT_L2 = 1e-4
#: Terms whose largest absolute gap is below this are uninformative.
INFORMATIVE_GAP = 1e-9


class RankingProblem(NamedTuple):
    """The gaps of every vehicle's wrong states to its truth.

    Attributes:
      gaps: (N, J, K) float64, ``f_ij - f_i0`` per vehicle, wrong state and term.
      mask: (N, J) bool, True for real wrong states (False: padding).
    """

    gaps: np.ndarray
    mask: np.ndarray


class WeightFit(NamedTuple):
    """Learned weights.

    Attributes:
      weights: (K,) the normalised weights ``w`` (mean 1 over the informative terms;
        uninformative terms 1).
      temperature: () ``tau`` of the softmax that ranks the states.
      informative: (K,) bool, False for terms with all gaps zero (held at 1).
      loss: () the minimum of the loss.
      converged: whether the solver reported success.
    """

    weights: np.ndarray
    temperature: float
    informative: np.ndarray
    loss: float
    converged: bool


def make_problem(truth_terms, wrong_terms, mask) -> RankingProblem:
    """Gaps from the term values of the truth (N, K) and of the wrong states (N, J, K)."""
    truth_terms = np.asarray(truth_terms, dtype=np.float64)
    wrong_terms = np.asarray(wrong_terms, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if truth_terms.ndim != 2 or wrong_terms.shape[:1] + wrong_terms.shape[2:] != truth_terms.shape:
        raise ValueError(
            f"truth terms (N, K) {truth_terms.shape} and wrong terms (N, J, K) "
            f"{wrong_terms.shape} do not agree"
        )
    if mask.shape != wrong_terms.shape[:2]:
        raise ValueError(f"mask {mask.shape} is not (N, J) {wrong_terms.shape[:2]}")
    if not (np.all(np.isfinite(truth_terms)) and np.all(np.isfinite(wrong_terms[mask]))):
        raise ValueError("term values contain NaN or infinity")
    gaps = np.where(mask[..., None], wrong_terms - truth_terms[:, None, :], 0.0)
    return RankingProblem(gaps, mask)


def ranking_loss(
    u, problem: RankingProblem, spread: float = DEFAULT_SPREAD, l2: float = DEFAULT_L2
):
    """``L(u)`` of the module docstring and its gradient (float64)."""
    u = np.asarray(u, dtype=np.float64)
    margins = -np.einsum("njk,k->nj", problem.gaps, u)  # -u . Delta
    margins = np.where(problem.mask, margins, -np.inf)
    # log(1 + sum_j exp(m_j)) = logsumexp([0, m_1, ..., m_J]), stable
    peak = np.maximum(np.max(margins, axis=1), 0.0)
    exp_margins = np.exp(margins - peak[:, None])
    exp_zero = np.exp(-peak)
    denominator = exp_zero + exp_margins.sum(axis=1)
    per_vehicle = peak + np.log(denominator)
    n = problem.gaps.shape[0]
    centred = u - u.mean()
    value = per_vehicle.mean() + spread * np.sum(centred**2) + l2 * np.sum(u**2)
    # d/du log(...) = sum_j p_j (-Delta_j), p_j the softmax weight of wrong state j
    p = exp_margins / denominator[:, None]
    grad = -np.einsum("nj,njk->k", p, problem.gaps) / n + 2 * spread * centred + 2 * l2 * u
    return float(value), grad


def scale_gaps(problem: RankingProblem) -> np.ndarray:
    """Per-term scale (K,): the median absolute gap over the real wrong states (1 where zero).

    The solver works on gaps divided by it, so that the pull towards equal weights and the
    ridge act on terms of different units alike; :func:`fit_weights` maps back.
    """
    absolute = np.abs(problem.gaps[problem.mask])
    scale = np.median(absolute, axis=0) if absolute.size else np.ones(problem.gaps.shape[-1])
    return np.where(scale > INFORMATIVE_GAP, scale, 1.0)


def informative_terms(problem: RankingProblem) -> np.ndarray:
    """(K,) bool: terms with at least one non-zero gap."""
    absolute = np.abs(problem.gaps[problem.mask])
    if absolute.size == 0:
        return np.zeros(problem.gaps.shape[-1], dtype=bool)
    return absolute.max(axis=0) > INFORMATIVE_GAP


def fit_weights(
    problem: RankingProblem,
    spread: float = DEFAULT_SPREAD,
    l2: float = DEFAULT_L2,
    scale: np.ndarray | None = None,
) -> WeightFit:
    """Minimises :func:`ranking_loss` over ``u >= 0`` (L-BFGS-B) and normalises.

    The loss is evaluated on gaps divided by ``scale`` (default :func:`scale_gaps`) so that the
    regularisers see comparable units; ``spread`` then pulls towards the weights that make every
    term's typical gap count alike. ``scale = ones`` regularises towards the paper's all-ones.

    Raises:
      ValueError: when no vehicle has a wrong state or no term is informative.
    """
    if not problem.mask.any():
        raise ValueError("no wrong states to learn from")
    informative = informative_terms(problem)
    if not informative.any():
        raise ValueError("every term has zero gaps: nothing to learn")
    k = problem.gaps.shape[-1]
    scale = scale_gaps(problem) if scale is None else np.asarray(scale, dtype=np.float64)
    keep = np.flatnonzero(informative)
    scaled = RankingProblem(problem.gaps[..., keep] / scale[keep], problem.mask)
    # only vehicles with at least one wrong state contribute
    has_wrong = scaled.mask.any(axis=1)
    scaled = RankingProblem(scaled.gaps[has_wrong], scaled.mask[has_wrong])
    start = np.ones(len(keep))
    result = minimize(
        ranking_loss,
        start,
        args=(scaled, spread, l2),
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, None)] * len(keep),
        options={"maxiter": 2000, "gtol": 1e-10, "ftol": 1e-14},
    )
    u = np.zeros(k)
    u[keep] = np.asarray(result.x) / scale[keep]
    total = u[keep].sum()
    if total <= 0:
        raise ValueError("the learned weights are all zero (the truth never wins)")
    weights = np.ones(k)
    weights[keep] = len(keep) * u[keep] / total
    return WeightFit(
        weights=weights,
        temperature=float(total / len(keep)),
        informative=informative,
        loss=float(result.fun),
        converged=bool(result.success),
    )


def truth_wins(problem: RankingProblem, weights) -> np.ndarray:
    """(N,) bool: the truth has a lower energy than every wrong state of its vehicle."""
    gaps = np.einsum("njk,k->nj", problem.gaps, np.asarray(weights, dtype=np.float64))
    return np.all(np.where(problem.mask, gaps > 0, True), axis=1)


def resample(problem: RankingProblem, rows: np.ndarray) -> RankingProblem:
    """The problem of the vehicles ``rows`` (with repeats: a bootstrap sample)."""
    return RankingProblem(problem.gaps[rows], problem.mask[rows])


def bootstrap_weights(
    problem: RankingProblem,
    n_resamples: int,
    seed: int,
    spread: float = DEFAULT_SPREAD,
    l2: float = DEFAULT_L2,
    groups=None,
) -> np.ndarray:
    """(n_resamples, K) weights refitted on vehicles drawn with replacement.

    ``groups`` (N,) draws whole groups instead of rows (the same vehicle seen in several rounds
    is one draw, so that the intervals do not count it twice). The gap scale is kept from the
    whole problem, so that every resample is regularised alike.
    """
    rng = np.random.default_rng(seed)
    scale = scale_gaps(problem)
    n = problem.gaps.shape[0]
    groups = np.arange(n) if groups is None else np.asarray(groups)
    labels, members = np.unique(groups, return_inverse=True)
    rows_of = [np.flatnonzero(members == g) for g in range(len(labels))]
    draws = []
    for _ in range(n_resamples):
        chosen = rng.integers(0, len(labels), size=len(labels))
        rows = np.concatenate([rows_of[g] for g in chosen])
        sample = resample(problem, rows)
        if not sample.mask.any() or not informative_terms(sample).any():
            continue
        draws.append(fit_weights(sample, spread, l2, scale).weights)
    return np.asarray(draws).reshape(-1, problem.gaps.shape[-1])
