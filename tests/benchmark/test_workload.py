"""The standard workload: shapes, determinism, and the face-count variants of the mesh."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.benchmark.workload import build_workload, with_faces
from vehrecon_jax.shape import load_shape_model
from vehrecon_jax.shape.model import synthesize


@pytest.fixture(scope="module")
def model():
    return load_shape_model()


def test_workload_shapes_and_determinism(model):
    a = build_workload(model, n_points=50, n_particles=6, heatmap_size=8, window=10, seed=3)
    b = build_workload(model, n_points=50, n_particles=6, heatmap_size=8, window=10, seed=3)
    assert a.obs.points.shape == (50, 3) and bool(np.all(a.obs.point_mask))
    assert a.obs.keypoint_heatmaps.shape == (2, model.appearance.shape[0], 8, 8)
    assert a.obs.wireframe_heatmaps.shape == (2, 4, 8, 8)
    assert a.obs.freespace_rho.shape == (10, 10)
    assert a.particles.translation.shape == (6, 2)
    assert a.particles.shape.shape == (6, model.n_components)
    np.testing.assert_array_equal(np.asarray(a.obs.points), np.asarray(b.obs.points))
    np.testing.assert_array_equal(np.asarray(a.particles.heading), np.asarray(b.particles.heading))


def _area(model, gamma):
    corners = np.asarray(synthesize(model, gamma), np.float64)[np.asarray(model.faces)]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return 0.5 * np.linalg.norm(cross, axis=1).sum()


@pytest.mark.parametrize("factor", [2, 4])
def test_split_faces_cover_the_same_surface_for_every_shape(model, factor):
    n_faces = int(model.faces.shape[0])
    split = with_faces(model, factor * n_faces)
    assert split.faces.shape == (factor * n_faces, 3)
    gamma = np.array([1.0, -0.5, 2.0], np.float32)[: model.n_components]
    assert _area(split, gamma) == pytest.approx(_area(model, gamma), rel=1e-5)


def test_fewer_faces_is_a_subset(model):
    subset = with_faces(model, 59)
    np.testing.assert_array_equal(np.asarray(subset.faces), np.asarray(model.faces)[:59])
