"""The vehicle state s = (t, theta, gamma) of the paper's "Problem statement"."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class VehicleState(NamedTuple):
    """One vehicle (or, with leading batch axes, many particles).

    Attributes:
      translation: (..., 2) position t of the V origin (bottom centre) in the ground frame G, m.
      heading: (...) theta, rotation about z_G from x_G to the vehicle's forward axis, radians.
      shape: (..., n_s) ASM coefficients gamma, in standard deviations (docs/conventions.md).
    """

    translation: jnp.ndarray
    heading: jnp.ndarray
    shape: jnp.ndarray

    @classmethod
    def create(cls, translation, heading, shape) -> VehicleState:
        return cls(
            jnp.asarray(translation, dtype=jnp.float32),
            jnp.asarray(heading, dtype=jnp.float32),
            jnp.asarray(shape, dtype=jnp.float32),
        )
