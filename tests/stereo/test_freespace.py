from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vehrecon_jax.config import SceneConfig
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.stereo.freespace import (
    build_free_space_grid,
    free_space_from_counts,
    grid_without,
)
from vehrecon_jax.stereo.ground_plane import GROUND, IGNORED, OBJECT


def test_rho_of_hand_made_counts():
    n_ground = np.array([[3, 0, 0], [1, 5, 0]])
    n_object = np.array([[1, 2, 0], [1, 0, 0]])
    grid = free_space_from_counts(n_ground, n_object, origin=(0.0, -0.375), cell_size=0.25)
    np.testing.assert_allclose(grid.rho, [[0.75, 0.0, 0.0], [0.5, 1.0, 0.0]])
    np.testing.assert_array_equal(grid.known, [[True, True, False], [True, True, False]])
    assert grid.rho.dtype == np.float32 and 0 <= grid.rho.min() and grid.rho.max() <= 1


def test_points_land_in_their_cells():
    frame = GroundFrame.level(1.65)  # G: x forward (= z_C), y left (= -x_C), z up (= -y_C)
    config = SceneConfig(cell_size_m=0.5, grid_range_m=10.0, grid_lateral_m=5.0)
    # in C: (x right, y down, z forward). Road at y = 1.65.
    points = np.array(
        [
            [0.1, 1.65, 2.2],  # ground, x_G 2.2, y_G -0.1
            [0.2, 1.60, 2.4],  # ground, same cell
            [0.3, 0.8, 2.3],  # object, same cell
            [-1.2, 1.0, 7.9],  # object, x_G 7.9, y_G 1.2
            [0.0, 1.0, 50.0],  # outside the grid: not counted
            [0.0, 1.65, 3.0],  # ignored label
        ]
    )
    labels = np.array([GROUND, GROUND, OBJECT, OBJECT, OBJECT, IGNORED])
    grid = build_free_space_grid(points, labels, frame, config)
    assert grid.rho.shape == (20, 20)
    np.testing.assert_allclose(grid.origin, [0.0, -5.0])
    i, j = grid.cell_index(np.array([2.2, -0.1]))
    assert (grid.n_ground[i, j], grid.n_object[i, j]) == (2, 1)
    assert grid.rho[i, j] == pytest.approx(2 / 3)
    i, j = grid.cell_index(np.array([7.9, 1.2]))
    assert grid.rho[i, j] == 0.0 and grid.known[i, j]
    assert grid.known.sum() == 2 and grid.n_ground.sum() == 2 and grid.n_object.sum() == 2
    xs, ys = grid.cell_centers()
    assert xs[i] - 0.25 <= 7.9 < xs[i] + 0.25 and ys[j] - 0.25 <= 1.2 < ys[j] + 0.25


def test_grid_is_a_jittable_pytree():
    grid = free_space_from_counts(np.ones((4, 3)), np.zeros((4, 3)), (0.0, 0.0), 0.25)
    leaves = jax.tree_util.tree_leaves(grid)
    assert len(leaves) == 6

    @jax.jit
    def free_area(g):
        return jnp.sum(g.rho * g.known) * g.cell_size**2

    assert float(free_area(grid)) == pytest.approx(12 * 0.0625)


@given(
    points=hnp.arrays(
        np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-12, 12)
    ),
    labels=st.lists(st.sampled_from([GROUND, OBJECT, IGNORED]), min_size=60, max_size=60),
)
def test_counts_add_up_and_rho_is_a_probability(points, labels):
    labels = np.array(labels[: points.shape[0]])
    frame = GroundFrame.level(1.65)
    config = SceneConfig(cell_size_m=0.5, grid_range_m=10.0, grid_lateral_m=5.0)
    grid = build_free_space_grid(points, labels, frame, config)
    xy = frame.to_ground(points)[:, :2]
    cell = np.floor((xy - np.array([0.0, -5.0])) / 0.5)  # the cell rule, also at the edges
    inside = np.all((cell >= 0) & (cell < 20), axis=1)
    assert grid.n_ground.sum() == np.sum(inside & (labels == GROUND))
    assert grid.n_object.sum() == np.sum(inside & (labels == OBJECT))
    assert np.all((grid.rho >= 0) & (grid.rho <= 1))
    np.testing.assert_array_equal(grid.known, grid.n_ground + grid.n_object > 0)
    assert np.all(grid.rho[~grid.known] == 0)


@given(seed=st.integers(0, 2**31 - 1), n_removed=st.integers(0, 60))
def test_grid_without_equals_the_grid_rebuilt_without_those_points(seed, n_removed):
    """Taking points out of the counts gives the grid built from the remaining points (the
    other way of computing it: relabel them IGNORED and bin everything again)."""
    rng = np.random.default_rng(seed)
    frame = GroundFrame.level(1.65)
    config = SceneConfig(cell_size_m=0.5, grid_range_m=10.0, grid_lateral_m=5.0)
    points = np.column_stack(
        [rng.uniform(-6, 6, 200), rng.uniform(0.5, 1.7, 200), rng.uniform(-1, 12, 200)]
    )
    labels = rng.choice([GROUND, OBJECT, IGNORED], size=200)
    grid = build_free_space_grid(points, labels, frame, config)
    removed = rng.choice(200, size=n_removed, replace=True)  # repeats count once
    relabelled = labels.copy()
    relabelled[removed] = IGNORED
    rebuilt = build_free_space_grid(points, relabelled, frame, config)
    got = grid_without(grid, points, labels, frame, removed, config)
    for field in ("rho", "known", "n_ground", "n_object", "origin", "cell_size"):
        np.testing.assert_array_equal(getattr(got, field), getattr(rebuilt, field), err_msg=field)
