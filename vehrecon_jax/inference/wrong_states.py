"""Wrong states around a vehicle's true pose: the negatives of energy-weight learning.

:mod:`vehrecon_jax.energy.weight_learning` ranks the true state of a vehicle against wrong ones.
This module draws the wrong ones, in the ground frame G (whose origin is the foot of the camera
centre, so a state's translation is also the direction of its viewing ray):

- ``position``: the true heading, the position moved 0.3-2.5 m in a uniform direction;
- ``along_ray``: moved 0.3-2.5 m towards or away from the camera (stereo's typical error);
- ``heading``: the true position, the heading turned by 4-60 deg either way;
- ``flip``: turned by 180 deg, position jittered by N(0, 0.2 m);
- ``mixed``: position moved by N(0, 0.5 m) per axis and heading by N(0, 10 deg).

Every state keeps the shape coefficients it is given (the energy's shape prior then has no say
between them). A drawn state counts as wrong only when it is at least ``min_position_m`` or
``min_heading_deg`` away from the truth (:func:`is_wrong`); the others are masked out, so that
nothing near the truth is ranked against it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.geometry.label_pose import wrap_angle_np

#: Kinds of wrong states, in the order :func:`draw_wrong_states` returns them.
KINDS = ("position", "along_ray", "heading", "flip", "mixed")
#: A state this far from the truth (or ``MIN_HEADING_DEG``) is wrong; nearer ones are not ranked
#: against it. Measured on the learning scenes (docs/results.md, learned weights): weights fitted
#: with 0.3 m / 4 deg cost the sampler 14 points of theta5 there, with 0.5 m / 10 deg 5 points.
MIN_POSITION_M = 0.5
MIN_HEADING_DEG = 10.0


class WrongStates(NamedTuple):
    """Drawn states of one vehicle (NumPy).

    Attributes:
      translation: (J, 2), heading: (J,), shape: (J, n_s) the states.
      kind: (J,) int, index into :data:`KINDS` (``len(KINDS)`` for states added by the caller,
        e.g. the sampler's estimates).
      position_error: (J,) metres, heading_error: (J,) degrees, to the truth.
      wrong: (J,) bool, :func:`is_wrong` of each state.
    """

    translation: np.ndarray
    heading: np.ndarray
    shape: np.ndarray
    kind: np.ndarray
    position_error: np.ndarray
    heading_error: np.ndarray
    wrong: np.ndarray


def pose_errors(translation, heading, true_translation, true_heading):
    """Position error (m) and absolute heading error (deg, in [0, 180]) of states to the truth."""
    position = np.linalg.norm(
        np.asarray(translation, dtype=np.float64) - np.asarray(true_translation), axis=-1
    )
    heading_error = np.degrees(
        np.abs(wrap_angle_np(np.asarray(heading, dtype=np.float64) - true_heading))
    )
    return position, heading_error


def is_wrong(
    position_error_m,
    heading_error_deg,
    min_position_m=MIN_POSITION_M,
    min_heading_deg=MIN_HEADING_DEG,
):
    """True where a state is at least ``min_position_m`` or ``min_heading_deg`` from the truth."""
    return (np.asarray(position_error_m) >= min_position_m) | (
        np.asarray(heading_error_deg) >= min_heading_deg
    )


def draw_wrong_states(
    rng: np.random.Generator,
    true_translation,
    true_heading: float,
    shape,
    n_per_kind: int = 12,
) -> WrongStates:
    """``n_per_kind`` states of every kind of the module docstring (``5 n_per_kind`` in all)."""
    t0 = np.asarray(true_translation, dtype=np.float64).reshape(2)
    shape = np.asarray(shape, dtype=np.float64).reshape(-1)
    n = n_per_kind
    translations, headings = [], []

    angle = rng.uniform(0, 2 * np.pi, n)
    radius = rng.uniform(0.3, 2.5, n)
    translations.append(t0 + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1))
    headings.append(np.full(n, true_heading))

    ray = t0 / max(np.linalg.norm(t0), 1e-9)
    along = rng.uniform(0.3, 2.5, n) * rng.choice([-1.0, 1.0], n)
    translations.append(t0 + along[:, None] * ray)
    headings.append(np.full(n, true_heading))

    turn = np.radians(rng.uniform(4.0, 60.0, n)) * rng.choice([-1.0, 1.0], n)
    translations.append(np.repeat(t0[None], n, axis=0))
    headings.append(true_heading + turn)

    translations.append(t0 + rng.normal(0.0, 0.2, (n, 2)))
    headings.append(np.full(n, true_heading + np.pi))

    translations.append(t0 + rng.normal(0.0, 0.5, (n, 2)))
    headings.append(true_heading + np.radians(rng.normal(0.0, 10.0, n)))

    translation = np.concatenate(translations)
    heading = wrap_angle_np(np.concatenate(headings))
    kind = np.repeat(np.arange(len(KINDS)), n)
    position_error, heading_error = pose_errors(translation, heading, t0, true_heading)
    return WrongStates(
        translation=translation,
        heading=heading,
        shape=np.repeat(shape[None], len(heading), axis=0),
        kind=kind,
        position_error=position_error,
        heading_error=heading_error,
        wrong=is_wrong(position_error, heading_error),
    )


def with_states(
    states: WrongStates, translation, heading, shape, true_translation, true_heading
) -> WrongStates:
    """``states`` with extra states appended (kind ``len(KINDS)``), e.g. the sampler's own
    estimates as hard negatives; their ``wrong`` flag is computed like the drawn ones'."""
    translation = np.asarray(translation, dtype=np.float64).reshape(-1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    shape = np.asarray(shape, dtype=np.float64).reshape(len(heading), -1)
    position_error, heading_error = pose_errors(
        translation, heading, true_translation, true_heading
    )
    return WrongStates(
        translation=np.concatenate([states.translation, translation]),
        heading=np.concatenate([states.heading, wrap_angle_np(heading)]),
        shape=np.concatenate([states.shape, shape]),
        kind=np.concatenate([states.kind, np.full(len(heading), len(KINDS))]),
        position_error=np.concatenate([states.position_error, position_error]),
        heading_error=np.concatenate([states.heading_error, heading_error]),
        wrong=np.concatenate([states.wrong, is_wrong(position_error, heading_error)]),
    )
