"""Exact overlap areas of convex polygons with axis-aligned cells: convex clipping + shoelace.

Polygons are fixed-size arrays of vertices (N, 2) in counter-clockwise order, so that they can be
jitted and vmapped. Repeated consecutive vertices are allowed (they add nothing to the area);
that is how a polygon with fewer than N vertices is stored.

- :func:`polygon_area`: the surveyor's (shoelace) formula ``A = 1/2 sum_k x_k y_{k+1} -
  x_{k+1} y_k``.
- :func:`clip_half_plane`: one Sutherland-Hodgman step against ``n . x <= c``; a convex polygon
  stays convex and gains at most one vertex.
- :func:`cell_overlap`: area of ``polygon ∩ cell`` by four clips.
- :func:`grid_overlaps`: the areas for every cell of a regular grid at once. With
  ``Q(a, b) = area(polygon ∩ {x <= a, y <= b})`` (two clips) at the grid's corners, the area in
  cell ``[a0, a1] x [b0, b1]`` is ``Q(a1, b1) - Q(a0, b1) - Q(a1, b0) + Q(a0, b0)``
  (inclusion-exclusion), which needs (Gx+1)(Gy+1) two-clip evaluations instead of Gx Gy four-clip
  ones, and makes the overlaps of a polygon inside the grid sum exactly to its area.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def polygon_area(vertices: jnp.ndarray) -> jnp.ndarray:
    """Signed shoelace area of (N, 2) vertices (positive for counter-clockwise order).

    Evaluated relative to the first vertex (the formula is translation invariant), so that the
    products stay at the scale of the polygon and do not cancel in float32 far from the origin.
    """
    local = vertices - vertices[0]
    x, y = local[:, 0], local[:, 1]
    return 0.5 * jnp.sum(x * jnp.roll(y, -1) - jnp.roll(x, -1) * y)


def _fill_gaps(points: jnp.ndarray, valid: jnp.ndarray) -> jnp.ndarray:
    """Replaces each invalid slot by the nearest valid point before it (cyclically).

    The result traces the same polygon (repeated vertices add zero area); all zeros when no slot
    is valid, i.e. the clipped polygon is empty.
    """
    index = jnp.where(valid, jnp.arange(points.shape[0]), -1)
    previous = jax.lax.cummax(index)
    previous = jnp.where(previous >= 0, previous, jnp.max(index))  # wrap to the last valid one
    return jnp.where(jnp.any(valid), points[jnp.maximum(previous, 0)], 0.0)


def clip_half_plane(vertices: jnp.ndarray, normal: jnp.ndarray, offset) -> jnp.ndarray:
    """Sutherland-Hodgman clip of a convex polygon (N, 2) to ``normal . x <= offset``.

    Each edge ``p -> q`` contributes at most two output vertices, in order: the crossing point
    if the edge crosses the line, then ``q`` if ``q`` is inside. So the output has 2N slots;
    unused slots repeat their predecessor (:func:`_fill_gaps`).

    Returns:
      (2N, 2) vertices of the clipped polygon.
    """
    q = vertices
    p = jnp.roll(vertices, 1, axis=0)  # p -> q runs over all edges
    dist_p = p @ normal - offset
    dist_q = q @ normal - offset
    p_in, q_in = dist_p <= 0, dist_q <= 0
    crosses = p_in != q_in
    denominator = jnp.where(crosses, dist_p - dist_q, 1.0)  # nonzero where it is used
    crossing = p + (dist_p / denominator)[:, None] * (q - p)
    points = jnp.stack([crossing, q], axis=1).reshape(-1, 2)
    valid = jnp.stack([crosses, q_in], axis=1).reshape(-1)
    return _fill_gaps(points, valid)


_LEFT, _RIGHT = jnp.array([-1.0, 0.0]), jnp.array([1.0, 0.0])
_BELOW, _ABOVE = jnp.array([0.0, -1.0]), jnp.array([0.0, 1.0])


def cell_overlap(vertices: jnp.ndarray, cell_min: jnp.ndarray, cell_max: jnp.ndarray):
    """Area of ``polygon ∩ [x0, x1] x [y0, y1]`` for a convex CCW polygon (N, 2)."""
    clipped = clip_half_plane(vertices, _RIGHT, cell_max[0])
    clipped = clip_half_plane(clipped, _ABOVE, cell_max[1])
    clipped = clip_half_plane(clipped, _LEFT, -cell_min[0])
    clipped = clip_half_plane(clipped, _BELOW, -cell_min[1])
    return polygon_area(clipped)


def quadrant_area(vertices: jnp.ndarray, corner: jnp.ndarray) -> jnp.ndarray:
    """``Q(a, b)``: area of ``polygon ∩ {x <= a, y <= b}`` for ``corner = (a, b)``."""
    clipped = clip_half_plane(vertices, _RIGHT, corner[0])
    return polygon_area(clip_half_plane(clipped, _ABOVE, corner[1]))


def grid_overlaps(vertices: jnp.ndarray, origin, cell_size, shape: tuple[int, int]):
    """Overlap areas (Gx, Gy) of a convex CCW polygon with the cells of a regular grid.

    Cell ``[ix, iy]`` is ``[ox + ix l, ox + (ix+1) l] x [oy + iy l, oy + (iy+1) l]``.
    Coordinates are taken relative to the grid origin first, which keeps float32 cancellation
    in the inclusion-exclusion at the scale of the grid, not of the world.
    """
    gx, gy = shape
    local = vertices - origin
    xs = jnp.arange(gx + 1, dtype=local.dtype) * cell_size
    ys = jnp.arange(gy + 1, dtype=local.dtype) * cell_size
    corners = jnp.stack(jnp.meshgrid(xs, ys, indexing="ij"), axis=-1)  # (gx+1, gy+1, 2)
    q = jax.vmap(jax.vmap(quadrant_area, in_axes=(None, 0)), in_axes=(None, 0))(local, corners)
    return q[1:, 1:] - q[:-1, 1:] - q[1:, :-1] + q[:-1, :-1]
