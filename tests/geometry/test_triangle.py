"""Exact point-to-triangle and point-to-mesh distances."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.geometry.triangle import (
    nearest_faces,
    point_mesh_distance_sq,
    point_triangle_distance_sq,
    triangle_constants,
    triangle_frames,
)
from vehrecon_jax.testing import reference

seeds = st.integers(0, 2**31 - 1)
mesh_distance_sq = jax.jit(point_mesh_distance_sq)


def _distance(points, triangles):
    with jax.enable_x64(True):
        return np.sqrt(np.asarray(mesh_distance_sq(jnp.asarray(points), jnp.asarray(triangles))))


@settings(max_examples=10)
@given(seeds)
def test_mesh_distance_equals_trimesh_on_random_meshes(seed):
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.icosphere(subdivisions=1)
    mesh.vertices = mesh.vertices * rng.uniform(0.5, 2.0, 3) + rng.normal(
        0, 0.15, mesh.vertices.shape
    )
    points = rng.normal(0, 1.5, (200, 3))
    _, expected, _ = trimesh.proximity.closest_point(mesh, points)
    assert np.allclose(_distance(points, mesh.vertices[mesh.faces]), expected, atol=1e-9)


TRIANGLE_KINDS = st.sampled_from(["random", "sliver", "segment", "point"])


def _triangle_case(seed, kind):
    """A random triangle of the given kind, 50 points around it and their Ericson distances."""
    rng = np.random.default_rng(seed)
    a, b, c = rng.normal(0, 1, (3, 3))
    if kind == "sliver":
        c = a + 0.5 * (b - a) + 1e-9 * rng.normal(size=3)
    elif kind == "segment":
        c = a + rng.uniform(-1, 2) * (b - a)
    elif kind == "point":
        b = c = a
    points = rng.normal(0, 2, (50, 3))
    expected = [np.linalg.norm(p - reference.closest_point_on_triangle(p, a, b, c)) for p in points]
    return np.array([[a, b, c]]), points, np.array(expected)


@settings(max_examples=30)
@given(seeds, TRIANGLE_KINDS)
def test_triangle_distance_equals_ericson_reference_in_every_region(seed, kind):
    """The pair loop's local-frame form (through the mesh distance's scan)."""
    triangle, points, expected = _triangle_case(seed, kind)
    assert np.allclose(_distance(points, triangle), expected, atol=1e-7)


@settings(max_examples=30)
@given(seeds, TRIANGLE_KINDS)
def test_3d_form_equals_ericson_reference_in_every_region(seed, kind):
    """The form the gradient is taken of (:func:`point_triangle_distance_sq`), on its own."""
    triangle, points, expected = _triangle_case(seed, kind)
    with jax.enable_x64(True):
        tri = triangle_constants(jnp.asarray(triangle))
        got = np.sqrt(np.asarray(point_triangle_distance_sq(jnp.asarray(points)[:, None], tri)))
    assert np.allclose(got[:, 0], expected, atol=1e-7)


@settings(max_examples=15)
@given(seeds)
def test_local_frame_form_agrees_with_3d_form_in_float32(seed):
    """The pair loop's local-frame form and the 3D form give the same float32 minimum.

    Points near the surface (where the Huber loss is quadratic and precision matters) and far.
    """
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.icosphere(subdivisions=2)
    vertices = mesh.vertices * rng.uniform(0.7, 2.2, 3) + rng.normal(0, 0.05, mesh.vertices.shape)
    triangles = jnp.asarray(vertices[mesh.faces], jnp.float32)
    near = mesh.sample(300, seed=seed % 1000) * 1.0
    near = near * rng.uniform(0.7, 2.2, 3) + rng.normal(0, 0.02, near.shape)
    points = jnp.asarray(np.concatenate([near, rng.normal(0, 3, (100, 3))]), jnp.float32)
    local = np.asarray(mesh_distance_sq(points, triangles))
    three_d = np.min(
        np.asarray(point_triangle_distance_sq(points[:, None], triangle_constants(triangles))),
        axis=1,
    )
    assert local.dtype == np.float32
    assert np.allclose(np.sqrt(local), np.sqrt(three_d), rtol=1e-5, atol=2e-4)
    frames = triangle_frames(triangles)
    assert np.all(np.isfinite(np.asarray(frames.rows)))


@settings(max_examples=15)
@given(seeds)
def test_distance_is_invariant_to_rigid_motion(seed):
    rng = np.random.default_rng(seed)
    triangles = rng.normal(0, 1, (20, 3, 3))
    points = rng.normal(0, 2, (40, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    shift = rng.normal(0, 10, 3)
    moved = _distance(points @ q.T + shift, triangles @ q.T + shift)
    assert np.allclose(moved, _distance(points, triangles), atol=1e-9)


@settings(max_examples=15)
@given(seeds)
def test_distance_is_zero_for_points_on_the_surface(seed):
    rng = np.random.default_rng(seed)
    triangles = rng.normal(0, 1, (10, 3, 3))
    face = rng.integers(0, 10, 100)
    weights = rng.dirichlet(np.ones(3), 100)
    weights[:10] = np.eye(3)[rng.integers(0, 3, 10)]  # vertices
    weights[10:20, rng.integers(0, 3)] = 0  # edges
    weights /= weights.sum(1, keepdims=True)
    points = np.einsum("pk,pkd->pd", weights, triangles[face])
    assert np.all(_distance(points, triangles) < 1e-7)
    d32 = np.sqrt(np.asarray(mesh_distance_sq(jnp.float32(points), jnp.float32(triangles))))
    assert np.all(d32 < 2e-3)  # float32: sqrt of a rounding error of order 1e-7


def test_nearest_face_attains_the_minimum():
    rng = np.random.default_rng(3)
    triangles = jnp.asarray(rng.normal(0, 1, (300, 3, 3)), jnp.float32)
    points = jnp.asarray(rng.normal(0, 2, (200, 3)), jnp.float32)
    face = nearest_faces(points, triangle_frames(triangles))
    all_pairs = jax.vmap(lambda f: point_triangle_distance_sq(points, triangle_constants(f[None])))(
        triangles
    )  # (faces, points)
    chosen = all_pairs[face, jnp.arange(200)]
    assert np.allclose(chosen, all_pairs.min(0), rtol=1e-4, atol=1e-7)


@jax.jit
@functools.partial(jax.value_and_grad, argnums=(0, 1))
def _value_and_grads(points, triangles):
    return jnp.sum(point_mesh_distance_sq(points, triangles))


@pytest.mark.parametrize(
    "triangle",
    [
        [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
        [[0, 0, 0], [1, 0, 0], [2, 0, 0]],  # collinear
        [[0, 0, 0], [1, 0, 0], [1, 0, 0]],  # two corners coincide
        [[1, 1, 1], [1, 1, 1], [1, 1, 1]],  # a point
    ],
)
def test_values_and_gradients_are_finite_for_degenerate_triangles_and_boundary_points(triangle):
    triangle = jnp.asarray([triangle], jnp.float32)
    # corners, edge midpoints, the centroid, a point above, a far point
    corners = triangle[0]
    points = jnp.concatenate(
        [
            corners,
            (corners + jnp.roll(corners, 1, 0)) / 2,
            corners.mean(0, keepdims=True),
            corners.mean(0, keepdims=True) + jnp.array([0.0, 0.0, 1.0]),
            jnp.array([[5.0, -3, 2]]),
        ]
    )

    value, grads = _value_and_grads(points, triangle)
    assert np.isfinite(value)
    assert all(np.all(np.isfinite(g)) for g in grads)


def test_gradient_matches_finite_differences_away_from_kinks():
    with jax.enable_x64(True):
        rng = np.random.default_rng(5)
        triangles = jnp.asarray(rng.normal(0, 1, (8, 3, 3)))
        points = jnp.asarray(rng.normal(0, 2, (30, 3)))

        def loss(t):
            return jnp.sum(point_mesh_distance_sq(points, t))

        loss = jax.jit(loss)
        grad = np.asarray(jax.jit(jax.grad(loss))(triangles))
        direction = rng.normal(size=triangles.shape)
        h = 1e-6
        numeric = (loss(triangles + h * direction) - loss(triangles - h * direction)) / (2 * h)
        assert float(numeric) == pytest.approx(float(np.sum(grad * direction)), rel=1e-5)
