"""Small synthetic shape models, so that the energy tests do not depend on the learned asset.

``box_model``: a 4 m x 1.8 m x 1.5 m box (8 corners + 2 keypoints outside the mesh, like wheel
centres), 12 faces, the 12 box edges as wireframe, three components that stretch length, width
and height. ``ellipsoid_model``: the convex hull of points on a car-sized ellipsoid, for
workloads with a realistic face count. Visibility tables: a keypoint (edge) is visible from a
viewpoint when the normal of the surface at it (at either end) faces the camera direction.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.spatial import ConvexHull

from vehrecon_jax.shape.model import ShapeModel

ELEVATIONS = np.array([0.05, 0.3])


def _visibility(normals: np.ndarray) -> np.ndarray:
    """(n_elev, 360, N) bool: ``normal . view_direction > 0`` (always True for zero normals)."""
    az = np.deg2rad(np.arange(360))
    out = np.zeros((len(ELEVATIONS), 360, len(normals)), dtype=bool)
    for e, elev in enumerate(ELEVATIONS):
        view = np.stack(
            [np.cos(az) * np.cos(elev), np.sin(az) * np.cos(elev), np.full_like(az, np.sin(elev))],
            axis=1,
        )
        out[e] = (view @ normals.T > 1e-9) | (np.linalg.norm(normals, axis=1) == 0)[None]
    return out


def _edge_sides(midpoints: np.ndarray, half_length: float, half_width: float) -> np.ndarray:
    x, y = midpoints[:, 0], midpoints[:, 1]
    return np.stack(
        [
            x > 0.6 * half_length,
            x < -0.6 * half_length,
            y > 0.6 * half_width,
            y < -0.6 * half_width,
        ],
        axis=1,
    )


def _assemble(mean, faces, edges, appearance, normals, half_length, half_width, n_types=3, seed=0):
    rng = np.random.default_rng(seed)
    mean = np.asarray(mean, dtype=np.float64)
    stretch = np.zeros((3,) + mean.shape)
    sigmas = np.array([0.4, 0.1, 0.15])
    for s in range(3):  # component s stretches axis s about the box centre, by sigma_s per std
        centre = 0.5 * (mean[:, s].max() + mean[:, s].min())
        half = 0.5 * (mean[:, s].max() - mean[:, s].min())
        stretch[s, :, s] = (mean[:, s] - centre) / half * sigmas[s] / 2
    vis_k = _visibility(normals)
    edge_normals = normals[edges[:, 0]] + normals[edges[:, 1]]
    vis_e = _visibility(edge_normals) | (vis_k[:, :, edges[:, 0]] | vis_k[:, :, edges[:, 1]])
    midpoints = mean[edges].mean(axis=1)
    return ShapeModel(
        mean=jnp.asarray(mean, jnp.float32),
        basis=jnp.asarray(stretch, jnp.float32),
        sigmas=jnp.asarray(sigmas, jnp.float32),
        faces=jnp.asarray(faces, jnp.int32),
        appearance=jnp.asarray(appearance, jnp.int32),
        edges=jnp.asarray(edges, jnp.int32),
        edge_sides=jnp.asarray(_edge_sides(midpoints, half_length, half_width)),
        edge_semantic=jnp.zeros(len(edges), bool),
        type_modes=jnp.asarray(rng.normal(0, 1, (n_types, 3)), jnp.float32),
        visibility_keypoints=jnp.asarray(vis_k),
        visibility_edges=jnp.asarray(vis_e),
        elevations=jnp.asarray(ELEVATIONS, jnp.float32),
        type_names=tuple(f"type{i}" for i in range(n_types)),
        keypoint_names=tuple(f"kp{i}" for i in range(len(mean))),
    )


def box_model() -> ShapeModel:
    hl, hw, h = 2.0, 0.9, 1.5
    corners = np.array([[x, y, z] for x in (hl, -hl) for y in (hw, -hw) for z in (0.0, h)])
    wheels = np.array([[1.3, hw, 0.35], [-1.3, -hw, 0.35]])
    mean = np.concatenate([corners, wheels])
    hull = ConvexHull(corners)
    faces = hull.simplices.copy()
    for f, (a, b, c) in enumerate(faces):  # orient outwards
        n = np.cross(corners[b] - corners[a], corners[c] - corners[a])
        if n @ (corners[[a, b, c]].mean(0) - [0, 0, h / 2]) < 0:
            faces[f] = [a, c, b]
    edges = np.array(
        [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(corners[i] != corners[j]) == 1]
    )
    normals = np.concatenate([(corners - [0, 0, h / 2]) / [hl, hw, h / 2], [[0, 1, 0], [0, -1, 0]]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return _assemble(mean, faces, edges, np.arange(10), normals, hl, hw)


def ellipsoid_model(
    n_vertices: int = 127, n_edges: int = 40, n_appearance: int = 36, seed: int = 0
) -> ShapeModel:
    """Convex hull of ``n_vertices`` points on a car-sized ellipsoid: ``2 n - 4`` faces."""
    rng = np.random.default_rng(seed)
    radii = np.array([2.1, 0.9, 0.75])
    direction = rng.normal(size=(n_vertices, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    mean = direction * radii + [0, 0, 0.75]
    hull = ConvexHull(mean)
    faces = hull.simplices.copy()
    for f, (a, b, c) in enumerate(faces):
        n = np.cross(mean[b] - mean[a], mean[c] - mean[a])
        if n @ (mean[[a, b, c]].mean(0) - [0, 0, 0.75]) < 0:
            faces[f] = [a, c, b]
    all_edges = np.unique(
        np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1),
        axis=0,
    )
    edges = all_edges[rng.choice(len(all_edges), n_edges, replace=False)]
    normals = direction / radii
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return _assemble(
        mean, faces, edges, np.arange(min(n_appearance, n_vertices)), normals, radii[0], radii[1]
    )
