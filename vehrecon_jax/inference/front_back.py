"""The front/back check after the sampler (beyond the paper; ``[smc] front_back_check``).

The 3D term of a car is nearly symmetric front to back, and the sampler's seeds gather in one of
the two modes within a few iterations, not always the lower one (KITTI 000046 before the
free-space fix: 1.053 turned against 1.062, ``docs/pipeline/README.md``). So each estimate
``s = (t, theta, gamma)`` is compared with its twin ``(t, theta + pi, gamma)`` and the lower total
energy wins: one extra energy evaluation per vehicle.

The functions take the energy as callables (``terms_of(states) -> [{name: value}]`` per vehicle,
``total(terms) -> float``), so inference stays coupled to the energy only through functions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from vehrecon_jax.inference.estimate import InferenceResult
from vehrecon_jax.state import VehicleState

TermsOf = Callable[[VehicleState], list[dict[str, float]]]


def turned_front_to_back(states: VehicleState) -> VehicleState:
    """The states turned by 180 degrees about the vertical: ``theta + pi`` wrapped to
    [-pi, pi) (computed in float64, stored float32), same ``t`` and ``gamma``."""
    heading = np.asarray(states.heading, dtype=np.float32).astype(np.float64)
    turned = np.mod(heading + 2 * np.pi, 2 * np.pi) - np.pi
    return states._replace(heading=turned.astype(np.float32))


def turn_if_lower(
    result: InferenceResult,
    terms: Sequence[Mapping[str, float]],
    terms_of: TermsOf,
    total: Callable[[Mapping[str, float]], float],
) -> tuple[InferenceResult, list[Mapping[str, float]], list[bool]]:
    """Each estimate of ``result`` (a leading vehicle axis, on the host) against itself turned
    front to back; where the turned state's total energy is strictly lower it replaces the
    estimate, with its energy and terms.

    Args:
      result: the sampler's result for the vehicles of a frame.
      terms: the unweighted terms of each estimate (``terms_of(result.estimate)``).
      terms_of: unweighted terms of states, per vehicle.
      total: the weighted total of one vehicle's terms.
    Returns:
      (result, terms, turned): ``turned[i]`` says whether vehicle ``i`` was turned.
    """
    estimate = result.estimate
    heading = np.asarray(estimate.heading, dtype=np.float32)
    turned_states = turned_front_to_back(estimate)
    turned_terms = terms_of(turned_states)
    lower = np.array([total(b) < total(a) for a, b in zip(terms, turned_terms, strict=True)])
    if not lower.any():
        return result, list(terms), [False] * len(terms)
    new_heading = np.where(lower, turned_states.heading, heading).astype(np.float32)
    energy = np.asarray(result.energy).copy()
    for i in np.flatnonzero(lower):
        energy[i] = total(turned_terms[i])
    result = result._replace(estimate=estimate._replace(heading=new_heading), energy=energy)
    terms = [b if flag else a for a, b, flag in zip(terms, turned_terms, lower, strict=True)]
    return result, terms, [bool(flag) for flag in lower]
