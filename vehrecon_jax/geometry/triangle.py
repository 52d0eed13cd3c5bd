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

Two forms of the same distance:

- :func:`point_triangle_distance_sq` works in the frame of the points from per-triangle constants
  (edge vectors, inverse squared edge lengths, unit normal, in-plane edge normals;
  :func:`triangle_constants`). It broadcasts and is what gradients are taken of.
- The loop over all point-face pairs (:func:`nearest_faces`, the forward value of
  :func:`point_mesh_distance_sq`) works in a local frame of each face (:func:`triangle_frames`):
  origin at a corner ``A``, first axis along the longest edge ``AB``, third axis the normal. The
  point's coordinates ``(u, v, h)`` cost 9 multiply-adds, and then
  ``d^2 = h^2 + d_2(u, v)^2`` with ``d_2`` the 2D distance to the triangle
  ``A = (0, 0), B = (L, 0), C = (c_u, c_v)`` (``c_v > 0``, counter-clockwise). Each edge ``k``
  gives, in its own unit direction, the along-edge coordinate ``a_k`` and the signed distance
  ``c_k`` to its line (positive inside); its segment distance is
  ``c_k^2 + (a_k - clip(a_k, 0, L_k))^2`` and the point lies inside iff ``min_k c_k >= 0``. For
  ``AB`` this is simply ``a = u, c = v``. With select-based minima
  (:mod:`~vehrecon_jax.geometry.select_minmax`) the compiled loop takes about 50 AVX-512
  instructions per face and 16 points, against 92 for the 3D form with ``jnp.minimum`` /
  ``jnp.clip`` (counted with ``objdump`` on the XLA dump); the values agree to rounding. A
  degenerate triangle is the segment ``AB`` (its longest edge) in this frame, with the inside
  test disabled.

The scan over faces carries a running minimum, which needs O(P) memory instead of the O(P F) of
a broadcast (measured 59 particles/s for the broadcast, docs/conventions.md); every operation is
written coordinate by coordinate so that XLA vectorises it over the points. The minimum over faces
is piecewise the distance to one face, so the derivative of :func:`point_mesh_distance_sq`
re-evaluates only the nearest face, which gives the gradient of the minimum.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.geometry.select_minmax import clip_finite, smaller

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


class TriangleFrames(NamedTuple):
    """Local frames of F triangles for the pair loop, all (F, ...) arrays (module docstring).

    A triangle's corners are rotated cyclically so that ``AB`` is its longest edge; the frame has
    its origin at ``A``, axis 1 along ``AB``, axis 3 the unit normal, axis 2 = axis 3 x axis 1.

    Attributes:
      rows: (F, 3, 3) the three unit axes as rows: ``(u, v, h) = rows @ x + offsets``.
      offsets: (F, 3) ``-rows @ A``.
      length: (F,) ``L = |AB|``.
      bc_direction: (F, 2) unit direction of ``C - B`` in the frame (``(1, 0)`` if ``B = C``).
      bc_length: (F,) ``|C - B|``.
      ca_direction: (F, 2) unit direction of ``C - A`` (the edge CA is walked from A to C).
      ca_length: (F,) ``|C - A|``.
      inside_threshold: (F,) 0 for a proper triangle, ``inf`` for a degenerate one (no face
        region: the inside test ``min_k c_k >= threshold`` never holds).
    """

    rows: jnp.ndarray
    offsets: jnp.ndarray
    length: jnp.ndarray
    bc_direction: jnp.ndarray
    bc_length: jnp.ndarray
    ca_direction: jnp.ndarray
    ca_length: jnp.ndarray
    inside_threshold: jnp.ndarray


def _unit_or_first_axis(vector, length):
    """``vector / length``; the first axis for a zero vector, so that a zero-length edge's
    segment distance, ``excess^2 + signed^2``, is the distance to its point."""
    safe = jnp.where(length > 0, length, 1.0)
    first_axis = jnp.zeros(vector.shape[-1], vector.dtype).at[0].set(1.0)
    return jnp.where((length > 0)[..., None], vector / safe[..., None], first_axis)


def triangle_frames(triangles: jnp.ndarray) -> TriangleFrames:
    """The local frames of ``triangles`` (F, 3, 3) for the pair loop (module docstring)."""
    dtype = triangles.dtype
    edge_sq = jnp.sum((jnp.roll(triangles, -1, axis=1) - triangles) ** 2, axis=-1)  # (F, 3)
    first = jnp.argmax(edge_sq, axis=1)  # corner that starts the longest edge
    order = (first[:, None] + jnp.arange(3)[None, :]) % 3
    corners = jnp.take_along_axis(triangles, order[:, :, None], axis=1)
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    ab, ac = b - a, c - a
    length = jnp.sqrt(jnp.sum(ab**2, axis=-1))
    cross = jnp.cross(ab, ac)
    cross_norm_sq = jnp.sum(cross**2, axis=-1)
    proper = cross_norm_sq > (DEGENERACY_SINE * length**2) ** 2

    x_axis = _unit_or_first_axis(ab, length)
    # Degenerate: any unit normal of the segment (cross with the axis least aligned with it).
    helper = jnp.eye(3, dtype=dtype)[jnp.argmin(jnp.abs(x_axis), axis=1)]
    fallback = jnp.cross(x_axis, helper)
    fallback = fallback / jnp.linalg.norm(fallback, axis=-1, keepdims=True)
    safe_cross = jnp.where(proper[:, None], cross, fallback)
    normal = safe_cross / jnp.linalg.norm(safe_cross, axis=-1, keepdims=True)
    y_axis = jnp.cross(normal, x_axis)
    rows = jnp.stack([x_axis, y_axis, normal], axis=1)
    offsets = -jnp.einsum("fij,fj->fi", rows, a)

    # C in the frame; a degenerate triangle is the segment AB: C is put on the axis.
    c_u = jnp.sum(ac * x_axis, axis=-1)
    c_v = jnp.where(proper, jnp.sum(ac * y_axis, axis=-1), 0.0)
    apex = jnp.stack([c_u, c_v], axis=-1)
    bc = apex - jnp.stack([length, jnp.zeros_like(length)], axis=-1)
    bc_length = jnp.linalg.norm(bc, axis=-1)
    ca_length = jnp.linalg.norm(apex, axis=-1)
    inside_threshold = jnp.where(proper, 0.0, jnp.inf).astype(dtype)
    return TriangleFrames(
        rows,
        offsets,
        length,
        _unit_or_first_axis(bc, bc_length),
        bc_length,
        _unit_or_first_axis(apex, ca_length),
        ca_length,
        inside_threshold,
    )


def _local_distance_sq_xyz(px, py, pz, frame: TriangleFrames):
    """Squared distance of points (coordinate arrays) to one triangle, in its local frame.

    The pair loop's form (module docstring); ``frame`` holds one triangle's fields.
    """
    rows, offsets = frame.rows, frame.offsets
    u = px * rows[0, 0] + py * rows[0, 1] + pz * rows[0, 2] + offsets[0]
    v = px * rows[1, 0] + py * rows[1, 1] + pz * rows[1, 2] + offsets[1]
    h = px * rows[2, 0] + py * rows[2, 1] + pz * rows[2, 2] + offsets[2]

    def excess(along, length):  # distance beyond the segment's ends along its direction
        return along - clip_finite(along, 0.0, length)

    # AB: along = u, signed distance = v.
    ab_excess = excess(u, frame.length)
    ab_sq = ab_excess * ab_excess + v * v
    # BC, from B = (L, 0).
    wu = u - frame.length
    bx, by = frame.bc_direction[0], frame.bc_direction[1]
    bc_along = wu * bx + v * by
    bc_signed = v * bx - wu * by
    bc_excess = excess(bc_along, frame.bc_length)
    bc_sq = bc_excess * bc_excess + bc_signed * bc_signed
    # CA, walked from A = (0, 0) to C: inside is to its right.
    cx, cy = frame.ca_direction[0], frame.ca_direction[1]
    ca_along = u * cx + v * cy
    ca_signed = u * cy - v * cx
    ca_excess = excess(ca_along, frame.ca_length)
    ca_sq = ca_excess * ca_excess + ca_signed * ca_signed

    inside = smaller(smaller(v, bc_signed), ca_signed) >= frame.inside_threshold
    boundary_sq = smaller(smaller(ab_sq, bc_sq), ca_sq)
    return h * h + jnp.where(inside, 0.0, boundary_sq)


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


#: Faces visited per step of the scans: each step reads the points and the running minimum
#: once for this many faces (measured about 10 % faster than one face per step at F = 236).
FACES_PER_STEP = 4


def _face_blocks(frames: TriangleFrames):
    """Frames and their face indices as (F / FACES_PER_STEP, FACES_PER_STEP, ...) blocks.

    The last block is filled up with copies of face 0, which cannot change a minimum (and, for
    :func:`nearest_faces`, carry index 0, a face at exactly the minimum distance if chosen).
    """
    n_faces = frames.rows.shape[0]
    n_blocks = -(-n_faces // FACES_PER_STEP)
    order = np.zeros(n_blocks * FACES_PER_STEP, np.int32)  # static: no gather of an arange
    order[:n_faces] = np.arange(n_faces)
    blocks = jax.tree_util.tree_map(
        lambda x: x[order].reshape((n_blocks, FACES_PER_STEP) + x.shape[1:]), frames
    )
    return blocks, jnp.asarray(order.reshape(n_blocks, FACES_PER_STEP))


def _block_faces(block):
    """The FACES_PER_STEP single-face slices of one block of :func:`_face_blocks`."""
    return [jax.tree_util.tree_map(lambda x, j=j: x[j], block) for j in range(FACES_PER_STEP)]


def nearest_faces(points: jnp.ndarray, frames: TriangleFrames) -> jnp.ndarray:
    """Index of the nearest face of a mesh for each point (ties: :func:`pack_distance_and_index`).

    A ``lax.scan`` over the F faces (:data:`FACES_PER_STEP` per step) with a running minimum
    over the P points, so memory is O(P). Not differentiable (an index);
    :func:`point_mesh_distance_sq` differentiates.

    Args:
      points: (P, 3).
      frames: local frames of F faces (:func:`triangle_frames`).
    Returns:
      (P,) int32 face indices.
    """
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]
    n_faces = frames.rows.shape[0]
    bits = index_bits(n_faces)

    def visit(best, block):
        for frame, index in _block_faces(block):
            distance_sq = _local_distance_sq_xyz(px, py, pz, frame)
            best = jnp.minimum(best, pack_distance_and_index(distance_sq, index, bits))
        return best, None

    int_type = jnp.int64 if points.dtype == jnp.float64 else jnp.int32
    init = jnp.full(points.shape[:1], jnp.iinfo(int_type).max, int_type)
    blocks = _face_blocks(frames)
    best, _ = jax.lax.scan(visit, init, blocks)
    return (best & ((1 << bits) - 1)).astype(jnp.int32)


def _min_distance_sq(points: jnp.ndarray, frames: TriangleFrames) -> jnp.ndarray:
    """``min_f d(x, f)^2`` by a scan over faces carrying only the running minimum."""
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]

    def visit(best, block):
        for frame, _ in _block_faces(block):
            best = smaller(best, _local_distance_sq_xyz(px, py, pz, frame))
        return best, None

    init = jnp.full(points.shape[:1], jnp.inf, points.dtype)
    blocks = _face_blocks(frames)
    best, _ = jax.lax.scan(visit, init, blocks)
    return best


def _distance_sq_to_nearest_face(points: jnp.ndarray, triangles: jnp.ndarray) -> jnp.ndarray:
    """The same minimum as the distance to the nearest face, re-evaluated differentiably."""
    frames = triangle_frames(jax.lax.stop_gradient(triangles))
    face = nearest_faces(jax.lax.stop_gradient(points), frames)
    nearest = jax.tree_util.tree_map(lambda x: x[face], triangle_constants(triangles))
    return point_triangle_distance_sq(points, nearest)


@jax.custom_jvp
def point_mesh_distance_sq(points: jnp.ndarray, triangles: jnp.ndarray) -> jnp.ndarray:
    """Squared distance ``d(x, M)^2 = min_f d(x, f)^2`` of points (P, 3) to a mesh (F, 3, 3).

    The value is the scan's running minimum (local-frame form). Differentiated (w.r.t. points and
    corners), the nearest face is found without gradients and the distance to that face alone is
    evaluated again (3D form): its derivative is the derivative of the minimum wherever the
    nearest face is unique.
    (Keeping the two apart saves the gather of per-point face constants in the forward pass,
    which costs about as much as the scan.)
    """
    return _min_distance_sq(points, triangle_frames(triangles))


@point_mesh_distance_sq.defjvp
def _point_mesh_distance_sq_jvp(primals, tangents):
    return jax.jvp(_distance_sq_to_nearest_face, primals, tangents)
