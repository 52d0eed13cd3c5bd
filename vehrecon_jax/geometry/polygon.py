"""Exact overlap areas of convex polygons with axis-aligned cells: convex clipping + shoelace.

Polygons are fixed-size arrays of vertices (N, 2) in counter-clockwise order, so that they can be
jitted and vmapped. Repeated consecutive vertices are allowed (they add nothing to the area);
that is how a polygon with fewer than N vertices is stored.

- :func:`polygon_area`: the surveyor's (shoelace) formula ``A = 1/2 sum_k x_k y_{k+1} -
  x_{k+1} y_k``.
- :func:`clip_half_plane`: one Sutherland-Hodgman step against the half-plane ``n . x <= c``,
  with a fixed-size output: every vertex is replaced by its nearest point in the half-plane and
  the crossings with the line are inserted. The result is the closed path ``pi(boundary)``, ``pi``
  the projection onto the half-plane; the stretches it runs along the clip line (going back and
  forth there, possibly) enclose no area, and the straight-line homotopy from the boundary to it
  never crosses a point inside the half-plane, so its winding numbers, and hence its shoelace
  area, are those of the clipped polygon. This holds for every sequence of clips, needs no
  compaction of vertices (no gathers), and doubles the vertex count per clip.
- :func:`cell_overlap`: area of ``polygon ∩ cell`` by four clips.
- :func:`grid_overlaps`: the areas for every cell of a regular grid at once. With
  ``Q(a, b) = area(polygon ∩ {x <= a, y <= b})`` (two clips) at the grid's corners, the area in
  cell ``[a0, a1] x [b0, b1]`` is ``Q(a1, b1) - Q(a0, b1) - Q(a1, b0) + Q(a0, b0)``
  (inclusion-exclusion), which needs (Gx+1)(Gy+1) quadrant areas instead of Gx Gy four-clip
  cell areas, and makes the overlaps of a polygon inside the grid sum exactly to its area. The
  x-clip is done once per grid column; the area below each row line then follows from Green's
  theorem edge by edge (:func:`_area_below`), fused by XLA into one loop: 16x faster than a
  second clip per corner (2,700 -> 43,900 particles/s for the 48 x 48 window, quiet machine).
"""

from __future__ import annotations

import jax.numpy as jnp


def polygon_area(vertices: jnp.ndarray) -> jnp.ndarray:
    """Signed shoelace area of (N, 2) vertices (positive for counter-clockwise order)."""
    return _area_xy(vertices[..., 0], vertices[..., 1])


def _area_xy(x, y):
    """Shoelace on coordinate arrays (..., N), relative to the first vertex (the formula is
    translation invariant), so that the products stay at the scale of the polygon and do not
    cancel in float32 far from the origin."""
    x, y = x - x[..., :1], y - y[..., :1]
    return 0.5 * jnp.sum(x * jnp.roll(y, -1, axis=-1) - jnp.roll(x, -1, axis=-1) * y, axis=-1)


def clip_half_plane(vertices: jnp.ndarray, normal: jnp.ndarray, offset) -> jnp.ndarray:
    """Clips a closed polygon (N, 2) to the half-plane ``normal . x <= offset`` (``normal`` unit).

    A Sutherland-Hodgman step with fixed-size output, as in the module doc: the path
    ``x -> pi(x)`` with ``pi`` the nearest-point projection onto the half-plane. Each edge
    ``p -> q`` emits two vertices, the crossing with the line if the edge crosses it (else a
    repeat of ``pi(p)``) and ``pi(q)``. Outside stretches of the boundary become stretches of
    the clip line, which enclose no area, so the shoelace area of the result is the area of the
    clipped polygon. No compaction (no gather) is needed, which keeps this cheap under ``vmap``.

    Returns:
      (2N, 2) vertices.
    """
    x, y = _clip_xy(vertices[:, 0], vertices[:, 1], normal[0], normal[1], offset)
    return jnp.stack([x, y], axis=-1)


def _clip_xy(x, y, nx, ny, offset):
    """:func:`clip_half_plane` on coordinate arrays (..., N) -> (..., 2N), for vectorisation."""
    px, py = jnp.roll(x, 1, axis=-1), jnp.roll(y, 1, axis=-1)  # p -> q runs over all edges
    dist_p = px * nx + py * ny - offset
    dist_q = x * nx + y * ny - offset
    crosses = (dist_p > 0) != (dist_q > 0)
    ratio = dist_p / jnp.where(crosses, dist_p - dist_q, 1.0)  # nonzero where it is used
    out_p, out_q = jnp.maximum(dist_p, 0.0), jnp.maximum(dist_q, 0.0)
    first_x = jnp.where(crosses, px + ratio * (x - px), px - out_p * nx)
    first_y = jnp.where(crosses, py + ratio * (y - py), py - out_p * ny)
    second_x, second_y = x - out_q * nx, y - out_q * ny

    def interleave(a, b):
        return jnp.stack([a, b], axis=-1).reshape(*a.shape[:-1], -1)

    return interleave(first_x, second_x), interleave(first_y, second_y)


def cell_overlap(vertices: jnp.ndarray, cell_min: jnp.ndarray, cell_max: jnp.ndarray):
    """Area of ``polygon ∩ [x0, x1] x [y0, y1]`` for a polygon (N, 2), by four clips."""
    x, y = vertices[:, 0], vertices[:, 1]
    x, y = _clip_xy(x, y, 1.0, 0.0, cell_max[0])
    x, y = _clip_xy(x, y, 0.0, 1.0, cell_max[1])
    x, y = _clip_xy(x, y, -1.0, 0.0, -cell_min[0])
    x, y = _clip_xy(x, y, 0.0, -1.0, -cell_min[1])
    return _area_xy(x, y)


def quadrant_area(vertices: jnp.ndarray, corner: jnp.ndarray) -> jnp.ndarray:
    """``Q(a, b)``: area of ``polygon ∩ {x <= a, y <= b}`` for ``corner = (a, b)``."""
    x, y = _clip_xy(vertices[:, 0], vertices[:, 1], 1.0, 0.0, corner[0])
    return _area_xy(*_clip_xy(x, y, 0.0, 1.0, corner[1]))


def _area_below(x, y, b):
    """Area of a closed path's region below ``y = b``: ``oint x d(min(y, b))`` (Green).

    A horizontal cut adds nothing to ``oint x dy``, and projecting the path onto ``y <= b``
    keeps the winding numbers of the points below the line (as in :func:`clip_half_plane`), so
    the integral of ``x`` along each edge over its part below ``b`` (a trapezoid) sums to the
    clipped area. Every term is elementwise in (path, b): XLA fuses it into one loop, with none
    of the vertex arrays a second clip would materialise for each corner.

    Args:
      x, y: (..., M) closed paths (edge k runs from vertex k to vertex k+1, cyclically).
      b: broadcastable to the paths' leading axes with a trailing axis of 1.
    """
    x = x - x[..., :1]  # oint dy = 0 on a closed path: a shift of x changes nothing but rounding
    xq, yq = jnp.roll(x, -1, axis=-1), jnp.roll(y, -1, axis=-1)
    below_p, below_q = y <= b, yq <= b
    dy = yq - y
    crossing = below_p != below_q  # then dy != 0
    t = (b - y) / jnp.where(crossing, dy, 1.0)
    x_cut = x + t * (xq - x)
    both = 0.5 * (x + xq) * dy
    from_p = 0.5 * (x + x_cut) * (b - y)
    to_q = 0.5 * (x_cut + xq) * (yq - b)
    part = jnp.where(below_p, jnp.where(below_q, both, from_p), jnp.where(below_q, to_q, 0.0))
    return jnp.sum(part, axis=-1)


def grid_overlaps(vertices: jnp.ndarray, origin, cell_size, shape: tuple[int, int]):
    """Overlap areas (Gx, Gy) of a polygon (N, 2) with the cells of a regular grid.

    Cell ``[ix, iy]`` is ``[ox + ix l, ox + (ix+1) l] x [oy + iy l, oy + (iy+1) l]``.
    Coordinates are taken relative to the grid origin first, which keeps float32 cancellation
    in the inclusion-exclusion at the scale of the grid, not of the world.
    """
    gx, gy = shape
    local = vertices - origin
    xs = jnp.arange(gx + 1, dtype=local.dtype) * cell_size  # corner coordinates
    ys = jnp.arange(gy + 1, dtype=local.dtype) * cell_size
    n = local.shape[0]
    # the clip x <= a depends on the column only: once per column, then y <= b per corner
    col_x, col_y = _clip_xy(
        jnp.broadcast_to(local[:, 0], (gx + 1, n)),
        jnp.broadcast_to(local[:, 1], (gx + 1, n)),
        1.0,
        0.0,
        xs[:, None],
    )  # (gx+1, 2n)
    q = _area_below(col_x[:, None, :], col_y[:, None, :], ys[None, :, None])  # (gx+1, gy+1)
    return q[1:, 1:] - q[:-1, 1:] - q[1:, :-1] + q[:-1, :-1]
