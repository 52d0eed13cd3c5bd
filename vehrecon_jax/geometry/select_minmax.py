"""Minimum, maximum and clip of finite arrays as a comparison and a select.

``jnp.minimum`` / ``jnp.maximum`` / ``jnp.clip`` propagate NaN. XLA's CPU backend emits that as
four AVX-512 instructions per operation (min, a NaN test and two blends) instead of two (a
compare and a blend). The inner loops over point-face and pixel-edge pairs consist largely of
minima and clamps, so this alone made the 3D term's pair loop 50 instead of 80 instructions per
16 pairs (measured on the compiled loop, ``objdump``). For finite inputs the values are the
same; with a NaN operand the result is the other operand (``smaller(nan, b) = b``) rather than
NaN, so use these only where the inputs are finite by construction (observations reject NaN
points; padded entries are finite).
"""

from __future__ import annotations

import jax.numpy as jnp


def smaller(a, b):
    """``min(a, b)`` for finite inputs."""
    return jnp.where(a < b, a, b)


def larger(a, b):
    """``max(a, b)`` for finite inputs."""
    return jnp.where(a > b, a, b)


def clip_finite(x, low, high):
    """``clip(x, low, high)`` for finite inputs with ``low <= high``."""
    return larger(smaller(x, high), low)
