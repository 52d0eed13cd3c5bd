"""Wrong states around a true pose: kinds, distances, the wrongness rule, appended estimates."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.geometry.label_pose import wrap_angle_np
from vehrecon_jax.inference.wrong_states import (
    KINDS,
    MIN_HEADING_DEG,
    MIN_POSITION_M,
    draw_wrong_states,
    is_wrong,
    pose_errors,
    with_states,
)


def test_pose_errors_by_hand():
    position, heading = pose_errors([[3.0, 4.0]], [np.pi - 0.1], [0.0, 0.0], -np.pi + 0.1)
    assert position[0] == pytest.approx(5.0)
    assert heading[0] == pytest.approx(np.degrees(0.2))  # across the wrap


def test_is_wrong_thresholds():
    assert not is_wrong(MIN_POSITION_M - 1e-6, MIN_HEADING_DEG - 1e-6)
    assert is_wrong(MIN_POSITION_M, 0.0)
    assert is_wrong(0.0, MIN_HEADING_DEG)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    x=st.floats(3, 60),
    y=st.floats(-15, 15),
    heading=st.floats(-np.pi, np.pi),
    n=st.integers(1, 8),
)
def test_draw_kinds_and_distances(seed, x, y, heading, n):
    t0 = np.array([x, y])
    shape = np.array([0.5, -1.0, 2.0])
    states = draw_wrong_states(np.random.default_rng(seed), t0, heading, shape, n)
    assert states.translation.shape == (5 * n, 2) and states.heading.shape == (5 * n,)
    np.testing.assert_array_equal(np.bincount(states.kind), [n] * len(KINDS))
    np.testing.assert_array_equal(states.shape, np.repeat(shape[None], 5 * n, axis=0))
    assert np.all((states.heading >= -np.pi) & (states.heading < np.pi))
    position, heading_error = pose_errors(states.translation, states.heading, t0, heading)
    np.testing.assert_array_equal(states.wrong, is_wrong(position, heading_error))
    by = {name: states.kind == i for i, name in enumerate(KINDS)}
    np.testing.assert_allclose(states.position_error, position)
    np.testing.assert_allclose(states.heading_error, heading_error)
    # position and along-ray moves: 0.3-2.5 m, heading kept
    for name in ("position", "along_ray"):
        assert np.all((position[by[name]] >= 0.3 - 1e-9) & (position[by[name]] <= 2.5 + 1e-9))
        np.testing.assert_allclose(heading_error[by[name]], 0.0, atol=1e-9)
    # along the viewing ray: the offset is parallel to t0 (the camera's foot is G's origin)
    offsets = states.translation[by["along_ray"]] - t0
    cross = offsets[:, 0] * t0[1] - offsets[:, 1] * t0[0]
    np.testing.assert_allclose(cross / np.linalg.norm(t0), 0.0, atol=1e-9)
    # heading turns: 4-60 deg at the true position
    assert np.all(heading_error[by["heading"]] >= 4 - 1e-6)
    assert np.all(heading_error[by["heading"]] <= 60 + 1e-6)
    np.testing.assert_allclose(position[by["heading"]], 0.0, atol=1e-12)
    # flips: 180 deg
    np.testing.assert_allclose(heading_error[by["flip"]], 180.0, atol=1e-6)
    assert np.all(states.wrong[by["flip"]])


def test_same_seed_same_states():
    a = draw_wrong_states(np.random.default_rng(5), [10.0, 1.0], 0.3, np.zeros(2))
    b = draw_wrong_states(np.random.default_rng(5), [10.0, 1.0], 0.3, np.zeros(2))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_with_states_appends_and_flags():
    base = draw_wrong_states(np.random.default_rng(0), [10.0, 0.0], 0.0, np.zeros(2), 2)
    more = with_states(
        base, [[10.1, 0.0], [10.0, 0.0]], [0.01, np.pi], np.zeros((2, 2)), [10.0, 0.0], 0.0
    )
    assert len(more.heading) == len(base.heading) + 2
    np.testing.assert_array_equal(more.kind[-2:], [len(KINDS)] * 2)
    # 0.1 m and 0.6 deg from the truth: not wrong; turned by 180: wrong
    np.testing.assert_array_equal(more.wrong[-2:], [False, True])
    assert more.heading[-1] == pytest.approx(wrap_angle_np(np.pi))
