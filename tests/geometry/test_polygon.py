"""Convex clipping, shoelace areas and exact rectangle/cell overlaps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.geometry.polygon import cell_overlap, clip_half_plane, grid_overlaps, polygon_area
from vehrecon_jax.testing import reference

seeds = st.integers(0, 2**31 - 1)
grid_overlaps_jit = jax.jit(grid_overlaps, static_argnums=(2, 3))
cell_overlap_jit = jax.jit(cell_overlap)


def rectangle(centre, length, width, angle):
    c, s = np.cos(angle), np.sin(angle)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [length / 2, width / 2]
    return local @ np.array([[c, s], [-s, c]]) + centre


def test_shoelace_area_of_known_polygons():
    assert float(polygon_area(jnp.array([[0.0, 0], [2, 0], [2, 3], [0, 3]]))) == 6.0
    assert float(polygon_area(jnp.array([[0.0, 0], [0, 3], [2, 3], [2, 0]]))) == -6.0
    assert float(polygon_area(jnp.array([[0.0, 0], [1, 0], [1, 0], [0, 1]]))) == 0.5  # repeat


def test_clipping_a_square_in_half():
    square = jnp.array([[0.0, 0], [2, 0], [2, 2], [0, 2]])
    clipped = clip_half_plane(square, jnp.array([1.0, 0.0]), 0.5)
    assert clipped.shape == (8, 2)
    assert float(polygon_area(clipped)) == pytest.approx(1.0)
    assert float(polygon_area(clip_half_plane(square, jnp.array([1.0, 0.0]), -1.0))) == 0.0


@settings(max_examples=25)
@given(seeds)
def test_cell_overlap_matches_reference_clipping(seed):
    rng = np.random.default_rng(seed)
    rect = rectangle(
        rng.uniform(-1, 1, 2), rng.uniform(0.2, 3), rng.uniform(0.2, 2), rng.uniform(-4, 4)
    )
    lo = rng.uniform(-1.5, 1.0, 2)
    hi = lo + rng.uniform(0.1, 1.5, 2)
    expected = reference.rectangle_cell_overlap(rect, lo[0], lo[1], hi[0], hi[1])
    with jax.enable_x64(True):
        value = float(cell_overlap_jit(jnp.asarray(rect), jnp.asarray(lo), jnp.asarray(hi)))
    assert value == pytest.approx(expected, abs=1e-12)


@settings(max_examples=15)
@given(seeds)
def test_grid_overlaps_match_per_cell_clipping_and_tile_the_area(seed):
    rng = np.random.default_rng(seed)
    # centre in [2.5, 4]^2 and half-diagonal <= sqrt(2^2 + 1^2) < 2.24: inside the grid for
    # every seed (a centre from [2, 4] let a corner leave it: seed 1761 failed the area check)
    rect = rectangle(
        rng.uniform(2.5, 4, 2), rng.uniform(0.5, 4), rng.uniform(0.3, 2), rng.uniform(-4, 4)
    )
    origin, cell, shape = np.array([0.2, -0.1]), 0.37, (18, 20)
    assert np.all(rect >= origin) and np.all(rect <= origin + cell * np.array(shape))
    with jax.enable_x64(True):
        grid = np.asarray(grid_overlaps_jit(jnp.asarray(rect), jnp.asarray(origin), cell, shape))
    expected = np.array(
        [
            [
                reference.rectangle_cell_overlap(
                    rect,
                    origin[0] + i * cell,
                    origin[1] + j * cell,
                    origin[0] + (i + 1) * cell,
                    origin[1] + (j + 1) * cell,
                )
                for j in range(shape[1])
            ]
            for i in range(shape[0])
        ]
    )
    assert np.allclose(grid, expected, atol=1e-12)
    # the rectangle lies inside the grid, so its cell overlaps sum to its area
    assert grid.sum() == pytest.approx(abs(reference.shoelace(rect)), rel=1e-12)
    grid32 = np.asarray(grid_overlaps_jit(jnp.float32(rect), jnp.float32(origin), cell, shape))
    assert np.allclose(grid32, expected, atol=2e-5)
    assert grid32.sum() == pytest.approx(abs(reference.shoelace(rect)), rel=1e-4)


@settings(max_examples=15)
@given(seeds)
def test_box_inside_one_cell_overlaps_only_that_cell(seed):
    rng = np.random.default_rng(seed)
    cell, ix, iy = 1.0, int(rng.integers(0, 5)), int(rng.integers(0, 5))
    centre = np.array([ix + 0.5, iy + 0.5]) + rng.uniform(-0.1, 0.1, 2)
    rect = rectangle(centre, rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5), rng.uniform(-4, 4))
    grid = np.array(grid_overlaps_jit(jnp.float32(rect), jnp.zeros(2), cell, (5, 5)))
    area = abs(reference.shoelace(rect))
    assert grid[ix, iy] == pytest.approx(area, rel=1e-4)
    grid[ix, iy] = 0
    assert np.all(np.abs(grid) < 1e-5)


def test_overlap_gradients_are_finite_at_touching_and_aligned_configurations():
    aligned = jnp.array([[0.0, 0], [1, 0], [1, 1], [0, 1]])  # edges on cell boundaries

    def total(v):
        return jnp.sum(grid_overlaps(v, jnp.zeros(2), 0.5, (4, 4)) ** 2)

    value_and_grad = jax.jit(jax.value_and_grad(total))
    for vertices in (aligned, aligned + 0.25, aligned + 5.0):  # on lines, inside, outside
        value, grad = value_and_grad(vertices)
        assert np.isfinite(float(value))
        assert np.all(np.isfinite(np.asarray(grad)))


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(-np.pi, np.pi),
    st.floats(0.3, 4.5),
    st.floats(0.3, 2.2),
)
def test_grid_overlaps_against_shapely(cx, cy, angle, length, width):
    """Every cell's overlap with a rotated rectangle (the free-space term's box) against
    shapely's polygon intersection (an independent library, a dev extra), in float64."""
    import shapely

    c, s = np.cos(angle), np.sin(angle)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [length / 2, width / 2]
    box = local @ np.array([[c, s], [-s, c]]) + [cx, cy]
    origin, cell, shape = np.array([-4.0, -4.0]), 0.5, (16, 16)
    with jax.enable_x64(True):
        ours = np.asarray(grid_overlaps(jnp.asarray(box), jnp.asarray(origin), cell, shape))
    polygon = shapely.Polygon(box)
    expected = np.array(
        [
            [
                polygon.intersection(
                    shapely.box(
                        origin[0] + i * cell,
                        origin[1] + j * cell,
                        origin[0] + (i + 1) * cell,
                        origin[1] + (j + 1) * cell,
                    )
                ).area
                for j in range(shape[1])
            ]
            for i in range(shape[0])
        ]
    )
    np.testing.assert_allclose(ours, expected, atol=1e-9)
