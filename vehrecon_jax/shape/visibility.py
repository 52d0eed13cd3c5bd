"""Self-occlusion look-up table (paper, "Keypoint likelihood": the visible keypoints for every
viewpoint, computed once from the rigid ASM topology).

For viewpoint azimuth ``vartheta`` (one bin per degree, 0..359, the convention of
:mod:`vehrecon_jax.geometry.viewpoint`: 0 = front seen head-on, 90 = left side) and elevation
``phi`` the direction from the vehicle to the camera in V is
``d = (cos phi cos vartheta, cos phi sin vartheta, sin phi)``. The camera is taken at infinity
(orthographic rays), which is what a table indexed by viewpoint alone can represent; at street
distances (5-40 m) the perspective rays of one vehicle diverge by a few degrees, i.e. about one
azimuth bin.

A point ``p`` is visible from ``d`` when the ray ``p + t d`` (``t > T_MIN``) hits no triangle of
the mesh, and -- for points on the surface -- its surface normal faces the camera
(``n . d > 0``; the area-weighted mean of the adjacent faces' normals, for vertices and for
points on edges alike). The normal test settles points whose ray grazes their own faces, and
hides e.g. a headlight corner from behind even where a ray would pass over the hood.
Keypoints in no face (wheel hubs) use the ray test alone. A wireframe edge is visible when the
majority of ``EDGE_SAMPLES`` points along it are.

Ray/triangle intersection: barycentric test in the image plane of the view (orthographic),
vectorised over rays x faces in JAX.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.shape import topology as topo

#: Default elevation bins: 0-30 deg (street-level car camera) in 7.5 deg steps; bin centres.
DEFAULT_ELEVATIONS_DEG = (3.75, 11.25, 18.75, 26.25)
#: Rays start this far (m) from their point, so that the point's own faces do not occlude it.
T_MIN = 0.01
#: Interior samples along each wireframe edge (fractions of its length).
EDGE_SAMPLES = (0.2, 0.4, 0.6, 0.8)


def view_directions(azimuth_rad, elevation_rad):
    """Unit direction(s) from the vehicle to the camera in V (see module docstring)."""
    ca, sa = jnp.cos(azimuth_rad), jnp.sin(azimuth_rad)
    ce, se = jnp.cos(elevation_rad), jnp.sin(elevation_rad)
    return jnp.stack([ce * ca, ce * sa, jnp.broadcast_to(se, jnp.shape(ca))], axis=-1)


def ray_blocked(origins, direction, triangles, t_min=T_MIN):
    """(R,) bool: ray ``origins[r] + t * direction`` hits one of ``triangles`` (F, 3, 3), t>t_min.

    Orthographic formulation: project points and triangles onto the plane orthogonal to the
    unit ``direction``; the ray from ``p`` hits triangle f iff ``p``'s projection lies in f's
    projection (barycentric test) and f's surface there lies more than ``t_min`` further along
    ``direction`` than ``p``. Triangles seen edge-on (degenerate projection) count as misses.
    """
    helper = jnp.where(jnp.abs(direction[2]) < 0.9, jnp.array([0.0, 0, 1]), jnp.array([1.0, 0, 0]))
    u1 = jnp.cross(direction, helper)
    u1 = u1 / jnp.linalg.norm(u1)
    u2 = jnp.cross(direction, u1)
    plane = jnp.stack([u1, u2], axis=-1)  # (3, 2)
    p2 = origins @ plane  # (R, 2)
    pd = origins @ direction  # (R,)
    t2 = triangles @ plane  # (F, 3, 2)
    td = triangles @ direction  # (F, 3)
    a = t2[:, 1] - t2[:, 0]
    b = t2[:, 2] - t2[:, 0]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    ok = jnp.abs(det) > 1e-10
    inv = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
    qx = p2[:, None, 0] - t2[None, :, 0, 0]  # (R, F)
    qy = p2[:, None, 1] - t2[None, :, 0, 1]
    beta = (qx * b[None, :, 1] - qy * b[None, :, 0]) * inv
    gamma = (qy * a[None, :, 0] - qx * a[None, :, 1]) * inv
    depth = td[None, :, 0] + beta * (td[:, 1] - td[:, 0]) + gamma * (td[:, 2] - td[:, 0])
    hit = ok & (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1) & (depth > pd[:, None] + t_min)
    return jnp.any(hit, axis=-1)


def _point_normals(points, faces, weights):
    """(P, 3) normalised sum of area-weighted face normals, ``weights`` (P, F) bool adjacency."""
    v0, v1, v2 = (points[faces[:, i]] for i in range(3))
    area_normals = 0.5 * np.cross(v1 - v0, v2 - v0)  # (F, 3), |.| = area
    summed = weights.astype(np.float64) @ area_normals
    norm = np.linalg.norm(summed, axis=1, keepdims=True)
    return np.where(norm > 1e-12, summed / np.maximum(norm, 1e-12), 0.0)


def _adjacency(n_points: int, faces: np.ndarray) -> np.ndarray:
    """(n_points, F) bool: face f contains point k."""
    adj = np.zeros((n_points, len(faces)), dtype=bool)
    for f, tri in enumerate(faces):
        adj[tri, f] = True
    return adj


def _edge_face_adjacency(edges: np.ndarray, faces: np.ndarray, n_points: int) -> np.ndarray:
    """(E, F) bool: face f contains both endpoints of edge e."""
    members = _adjacency(n_points, faces)
    return members[edges[:, 0]] & members[edges[:, 1]]


@jax.jit
def _visible_for_views(points, normals, has_normal, triangles, directions):
    """(V, P) visibility of ``points`` (P, 3) with unit ``normals`` for view directions (V, 3)."""

    def one(direction):
        facing = (normals @ direction > 0) | ~has_normal
        return facing & ~ray_blocked(points, direction, triangles)

    return jax.lax.map(one, directions)


def visibility_table(
    keypoints: np.ndarray,
    faces: np.ndarray = topo.FACES,
    edges: np.ndarray = topo.EDGES,
    elevations_deg=DEFAULT_ELEVATIONS_DEG,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Visibility of keypoints and wireframe edges for 360 azimuth degrees x elevation bins.

    Returns (visibility_keypoints (n_elev, 360, K) bool, visibility_edges (n_elev, 360, E) bool,
    elevations (n_elev,) radians), for the mesh ``keypoints[faces]``.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    faces = np.asarray(faces)
    edges = np.asarray(edges)
    triangles = kp[faces]
    kp_faces = _adjacency(len(kp), faces)
    fractions = np.asarray(EDGE_SAMPLES)
    a, b = kp[edges[:, 0]], kp[edges[:, 1]]
    samples = a[:, None] + fractions[None, :, None] * (b - a)[:, None]  # (E, S, 3)
    edge_faces = _edge_face_adjacency(edges, faces, len(kp))
    normals = np.concatenate(
        [
            _point_normals(kp, faces, kp_faces),
            np.repeat(_point_normals(kp, faces, edge_faces), len(fractions), axis=0),
        ]
    )
    points = np.concatenate([kp, samples.reshape(-1, 3)])
    has_normal = np.linalg.norm(normals, axis=1) > 0.5
    elevations = np.deg2rad(np.asarray(elevations_deg, dtype=np.float64))
    az = np.deg2rad(np.arange(360.0))
    grid_el, grid_az = np.meshgrid(elevations, az, indexing="ij")
    directions = np.asarray(view_directions(grid_az.ravel(), grid_el.ravel()))
    visible = np.asarray(
        _visible_for_views(
            jnp.asarray(points, jnp.float32),
            jnp.asarray(normals, jnp.float32),
            jnp.asarray(has_normal),
            jnp.asarray(triangles, jnp.float32),
            jnp.asarray(directions, jnp.float32),
        )
    ).reshape(len(elevations), 360, -1)
    n_k = len(kp)
    vis_k = visible[..., :n_k]
    per_sample = visible[..., n_k:].reshape(len(elevations), 360, len(edges), len(fractions))
    vis_e = per_sample.sum(axis=-1) * 2 > len(fractions)
    return vis_k, vis_e, elevations.astype(np.float32)
