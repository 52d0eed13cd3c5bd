"""The vectorised NumPy peer of the 3D term: hand-computed distances in each Voronoi region,
trimesh's closest points on random triangles (another library), and the loop reference's E_3D."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.benchmark import baselines
from vehrecon_jax.benchmark.workload import build_workload
from vehrecon_jax.shape import load_shape_model
from vehrecon_jax.testing import reference

UNIT = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])


@pytest.mark.parametrize(
    ("point", "expected_sq"),
    [
        ((0.2, 0.2, 1.0), 1.0),  # above the face
        ((-1.0, -1.0, 0.0), 2.0),  # vertex a
        ((2.0, -1.0, 0.0), 2.0),  # vertex b
        ((-1.0, 3.0, 0.0), 5.0),  # vertex c
        ((0.5, -1.0, 0.0), 1.0),  # edge ab
        ((-1.0, 0.5, 0.0), 1.0),  # edge ac
        ((1.0, 1.0, 0.0), 0.5),  # edge bc: distance 1 / sqrt(2) to x + y = 1
        ((0.25, 0.25, 0.0), 0.0),  # in the face
    ],
)
def test_each_region_by_hand(point, expected_sq):
    got = baselines.closest_point_distance_sq(np.array([point]), UNIT)
    assert got.shape == (1, 1)
    assert got[0, 0] == pytest.approx(expected_sq, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_matches_trimesh_on_random_triangles(seed):
    trimesh = pytest.importorskip("trimesh")
    rng = np.random.default_rng(seed)
    triangles = rng.normal(size=(6, 3, 3))
    points = rng.normal(scale=2.0, size=(40, 3))
    got = np.sqrt(baselines.closest_point_distance_sq(points, triangles).min(axis=1))
    mesh = trimesh.Trimesh(triangles.reshape(-1, 3), np.arange(18).reshape(6, 3), process=False)
    _, expected, _ = trimesh.proximity.closest_point(mesh, points)
    np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-9)


def test_e3d_agrees_with_the_loop_reference():
    model = load_shape_model()
    workload = build_workload(model, n_points=60, n_particles=3, heatmap_size=8, window=10, seed=5)
    for index in range(3):
        state = baselines.particle(workload.particles, index)
        expected = reference.e_3d(state, workload.obs, model)
        got64 = baselines.numpy_vectorised_3d(state, workload.obs, model, dtype=np.float64)
        got32 = baselines.numpy_vectorised_3d(state, workload.obs, model)
        assert got64 == pytest.approx(expected, rel=1e-9)
        assert got32 == pytest.approx(expected, rel=1e-4)
