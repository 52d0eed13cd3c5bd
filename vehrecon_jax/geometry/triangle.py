"""Exact Euclidean distance from points to triangles and to triangle meshes.

The closest point of a triangle ``(a, b, c)`` to a point ``p`` lies in one of seven Voronoi
regions: the face, one of the three edges or one of the three vertices. We use the equivalent
split into two cases:

- ``p`` projects orthogonally into the triangle (it lies on the inner side of the three planes
  through the edges that contain the normal): the distance is the distance to the plane,
  ``d^2 = (n . (p - a))^2`` with the unit normal ``n``;
- otherwise the closest point lies on the boundary, and ``d^2`` is the smallest squared distance
  to the three edge *segments* (a segment's clamped projection covers its two vertex regions).

A degenerate triangle (collinear or coincident corners) is a segment or a point; it has no face
region, and the second case alone is then exact. The test for it is relative (the sine of the
largest angle below 1e-6), so it does not depend on the triangle's size.

Per-triangle constants (edge vectors, inverse squared edge lengths, unit normal, in-plane edge
normals) are computed once per mesh (:func:`triangle_constants`), so that the inner loop over
point-face pairs is a handful of fused multiply-adds, written coordinate by coordinate so that
XLA vectorises it over the points. :func:`nearest_faces` runs that loop as a ``lax.scan`` over
faces carrying a running minimum, which needs O(P) memory instead of the O(P F) of a broadcast
(measured 59 particles/s for the broadcast, DESIGN.md). The minimum over faces is piecewise the
distance to one face, so :func:`point_mesh_distance_sq` re-evaluates only the nearest face, which
gives the exact value and the gradient of the minimum.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

#: A triangle counts as degenerate when |ab x ac| <= this times its longest squared edge.
DEGENERACY_SINE = 1e-6


class TriangleConstants(NamedTuple):
    """Quantities of F triangles that the distance needs, all (F, ...) arrays.

    Attributes:
      corners: (F, 3, 3) corners a, b, c.
      edges: (F, 3, 3) edge vectors b - a, c - b, a - c (edge k starts at corner k).
      inv_length_sq: (F, 3) 1 / |edge k|^2 (0 for an edge of zero length).
      normal: (F, 3) unit normal (ab x ac) / |ab x ac|; zeros for degenerate triangles.
      edge_normals: (F, 3, 3) in-plane normals ``(ab x ac) x edge_k`` pointing into the triangle.
      proper: (F,) bool, False for degenerate triangles (no face region).
    """

    corners: jnp.ndarray
    edges: jnp.ndarray
    inv_length_sq: jnp.ndarray
    normal: jnp.ndarray
    edge_normals: jnp.ndarray
    proper: jnp.ndarray


def triangle_constants(triangles: jnp.ndarray) -> TriangleConstants:
    """Precomputes the per-triangle constants of ``triangles`` (F, 3, 3) (corners a, b, c)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    edges = jnp.stack([b - a, c - b, a - c], axis=1)
    length_sq = jnp.sum(edges**2, axis=-1)
    inv_length_sq = jnp.where(length_sq > 0, 1.0 / jnp.where(length_sq > 0, length_sq, 1.0), 0.0)
    cross = jnp.cross(b - a, c - a)
    cross_norm_sq = jnp.sum(cross**2, axis=-1)
    longest_sq = jnp.max(length_sq, axis=-1)
    proper = cross_norm_sq > (DEGENERACY_SINE * longest_sq) ** 2
    safe_norm = jnp.sqrt(jnp.where(proper, cross_norm_sq, 1.0))
    normal = jnp.where(proper[:, None], cross / safe_norm[:, None], 0.0)
    edge_normals = jnp.cross(cross[:, None, :], edges)
    return TriangleConstants(triangles, edges, inv_length_sq, normal, edge_normals, proper)


def point_triangle_distance_sq(points: jnp.ndarray, tri: TriangleConstants) -> jnp.ndarray:
    """Exact squared distance of points to triangles, broadcasting.

    Args:
      points: (..., 3).
      tri: constants of one triangle each, with leading shapes broadcastable against the points'
        (e.g. the constants of a single face, ``corners`` (3, 3), or one face per point).
    Returns:
      (...) squared distances.
    """
    return _distance_sq_xyz(points[..., 0], points[..., 1], points[..., 2], tri)


def _distance_sq_xyz(px, py, pz, tri: TriangleConstants):
    """:func:`point_triangle_distance_sq` on coordinate arrays.

    Written coordinate by coordinate (structure of arrays): with the trailing axis of length 3
    gone, XLA vectorises over the points, which is what makes the scan over faces fast.
    """

    def dot(x, y, z, vector):
        return x * vector[..., 0] + y * vector[..., 1] + z * vector[..., 2]

    inside = tri.proper
    boundary_sq = None
    for k in range(3):  # corner k and the edge starting at it
        corner, edge = tri.corners[..., k, :], tri.edges[..., k, :]
        wx, wy, wz = px - corner[..., 0], py - corner[..., 1], pz - corner[..., 2]
        if k == 0:
            plane_sq = dot(wx, wy, wz, tri.normal) ** 2
        inside = inside & (dot(wx, wy, wz, tri.edge_normals[..., k, :]) >= 0)
        t = jnp.clip(dot(wx, wy, wz, edge) * tri.inv_length_sq[..., k], 0.0, 1.0)
        rx, ry, rz = wx - t * edge[..., 0], wy - t * edge[..., 1], wz - t * edge[..., 2]
        segment_sq = rx * rx + ry * ry + rz * rz
        boundary_sq = segment_sq if boundary_sq is None else jnp.minimum(boundary_sq, segment_sq)
    return jnp.where(inside, plane_sq, boundary_sq)


def index_bits(n_items: int) -> int:
    """Bits needed for the indices 0 .. n_items - 1 (at least 1)."""
    return max(1, (n_items - 1).bit_length())


def pack_distance_and_index(distance_sq, index, bits: int):
    """``distance_sq`` (>= 0) as integer bits with the lowest ``bits`` mantissa bits = ``index``.

    Non-negative IEEE floats order like their bit patterns, so the integer minimum of packed
    values is attained by (one of) the nearest items, and carries its index along: one minimum
    instead of a minimum plus a select, which XLA would compute as two fusions that evaluate
    the whole distance twice (measured: about 2.5x slower). Only the ranking uses the packed
    value, with its remaining mantissa bits (float32: a relative resolution of
    ``2**(bits - 23)``, 3e-5 for 256 faces); the distance itself is evaluated again exactly for
    the chosen item. The integer type matches the float's width (int32 / int64). Also used by
    the wireframe term for its nearest edges.
    """
    int_type = jnp.int64 if distance_sq.dtype == jnp.float64 else jnp.int32
    keep = jnp.asarray(-(1 << bits), int_type)  # ...1110000: clears the low bits
    return (jax.lax.bitcast_convert_type(distance_sq, int_type) & keep) | index.astype(int_type)


def nearest_faces(points: jnp.ndarray, tri: TriangleConstants) -> jnp.ndarray:
    """Index of the nearest face of a mesh for each point (ties: :func:`pack_distance_and_index`).

    A ``lax.scan`` over the F faces with a running minimum over the P points, so memory is
    O(P). Not differentiable (an index); :func:`point_mesh_distance_sq` differentiates.

    Args:
      points: (P, 3).
      tri: constants of F faces.
    Returns:
      (P,) int32 face indices.
    """
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]
    n_faces = tri.corners.shape[0]
    bits = index_bits(n_faces)

    def visit(best, face):
        index, constants = face
        packed = pack_distance_and_index(_distance_sq_xyz(px, py, pz, constants), index, bits)
        return jnp.minimum(best, packed), None

    int_type = jnp.int64 if points.dtype == jnp.float64 else jnp.int32
    init = jnp.full(points.shape[:1], jnp.iinfo(int_type).max, int_type)
    best, _ = jax.lax.scan(visit, init, (jnp.arange(n_faces, dtype=jnp.int32), tri))
    return (best & ((1 << bits) - 1)).astype(jnp.int32)


def _min_distance_sq(points: jnp.ndarray, tri: TriangleConstants) -> jnp.ndarray:
    """``min_f d(x, f)^2`` by a scan over faces carrying only the running minimum."""
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]

    def visit(best, constants):
        return jnp.minimum(best, _distance_sq_xyz(px, py, pz, constants)), None

    best, _ = jax.lax.scan(visit, jnp.full(points.shape[:1], jnp.inf, points.dtype), tri)
    return best


def _distance_sq_to_nearest_face(points: jnp.ndarray, triangles: jnp.ndarray) -> jnp.ndarray:
    """The same minimum as the distance to the nearest face, re-evaluated differentiably."""
    tri = triangle_constants(triangles)
    face = nearest_faces(jax.lax.stop_gradient(points), jax.lax.stop_gradient(tri))
    nearest = jax.tree_util.tree_map(lambda x: x[face], tri)
    return point_triangle_distance_sq(points, nearest)


@jax.custom_jvp
def point_mesh_distance_sq(points: jnp.ndarray, triangles: jnp.ndarray) -> jnp.ndarray:
    """Squared distance ``d(x, M)^2 = min_f d(x, f)^2`` of points (P, 3) to a mesh (F, 3, 3).

    The value is the scan's running minimum. Differentiated (w.r.t. points and corners), the
    nearest face is found without gradients and the distance to that face alone is evaluated
    again: its derivative is the derivative of the minimum wherever the nearest face is unique.
    (Keeping the two apart saves the gather of per-point face constants in the forward pass,
    which costs about as much as the scan.)
    """
    return _min_distance_sq(points, triangle_constants(triangles))


@point_mesh_distance_sq.defjvp
def _point_mesh_distance_sq_jvp(primals, tangents):
    return jax.jvp(_distance_sq_to_nearest_face, primals, tangents)
