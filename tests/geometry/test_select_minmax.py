"""select_minmax: the same values as jnp.minimum / maximum / clip on finite inputs."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vehrecon_jax.geometry.select_minmax import clip_finite, larger, smaller

finite = hnp.arrays(
    np.float32,
    hnp.array_shapes(min_dims=1, max_dims=3, max_side=5),
    elements=st.floats(-1e6, 1e6, width=32, allow_subnormal=False),
)


@settings(max_examples=50)
@given(finite, st.data())
def test_equal_to_jnp_on_finite_inputs(a, data):
    b = data.draw(
        hnp.arrays(
            np.float32, a.shape, elements=st.floats(-1e6, 1e6, width=32, allow_subnormal=False)
        )
    )
    assert np.array_equal(smaller(a, b), jnp.minimum(a, b))
    assert np.array_equal(larger(a, b), jnp.maximum(a, b))
    low, high = np.minimum(a, b), np.maximum(a, b)
    x = data.draw(
        hnp.arrays(
            np.float32, a.shape, elements=st.floats(-1e6, 1e6, width=32, allow_subnormal=False)
        )
    )
    assert np.array_equal(clip_finite(x, low, high), jnp.clip(x, low, high))
    assert smaller(a, b).dtype == jnp.float32


def test_infinities_and_the_documented_nan_behaviour():
    inf = jnp.float32(jnp.inf)
    assert float(smaller(inf, 2.0)) == 2.0 and float(larger(-inf, 2.0)) == 2.0
    assert float(smaller(jnp.nan, 3.0)) == 3.0  # the other operand, not NaN (docstring)
