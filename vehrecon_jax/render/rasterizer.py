"""A vectorised NumPy z-buffer rasteriser for triangle meshes seen by a pinhole camera.

Math. A vertex ``X = (x, y, z)`` of the camera frame (x right, y down, z forward) projects to
``u = fx x / z + cx``, ``v = fy y / z + cy``; pixel ``(row i, column j)`` has its centre at
``(u, v) = (j, i)`` (the OpenCV/KITTI convention). For a triangle with projected corners
``p0, p1, p2`` the screen-space barycentric weights of a pixel centre ``p`` are the normalised edge
functions ``b_k(p) = E_k(p) / E(p_0, p_1, p_2)`` (each linear in ``p``); the pixel is covered when
all three are >= 0 (either winding, so meshes need no consistent orientation and shared edges leave
no gaps). Inverse depth is affine in screen space, ``1/z = sum_k b_k / z_k``; attributes are
interpolated perspective-correctly with ``w_k = (b_k / z_k) / sum_j (b_j / z_j)``.

Vectorisation (scanline). Every (triangle, bounding-box row) pair is one array element; the
covered span of the row is the intersection of the three half-planes ``b_k >= 0`` along it, so
exactly the covered pixels become fragments (no wasted candidates, whatever the triangle's size),
expanded with ``np.repeat``. The z-test is an ``np.maximum.at`` over inverse depths of all
fragments, followed
by a scatter of the winners' face ids (ties between coplanar faces are resolved arbitrarily). No
Python loop runs over pixels or over triangles; the loops are over the few size groups and chunks.

Triangles with a corner closer than ``near`` are dropped (no clipping): scene geometry is built so
that nothing the camera sees comes that close.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Intrinsics(NamedTuple):
    """Pinhole intrinsics and image size (pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


class Fragments(NamedTuple):
    """The visible surface per pixel.

    Attributes:
      face: (H, W) int32 index of the visible face, -1 where nothing was drawn.
      depth: (H, W) float32 camera z of the visible surface, +inf where nothing was drawn.
      weights: (H, W, 3) float32 perspective-correct barycentric weights of the visible face's
        corners (0 where nothing was drawn); ``sum_k weights_k X_k`` is the surface point.
      coverage: (G, H, W) bool, for each face group (``groups`` argument) every pixel any of its
        faces covers *ignoring occlusion by other geometry*: the group's full projection, clipped
        to the image. Shape (0, H, W) when no groups are given.
    """

    face: np.ndarray
    depth: np.ndarray
    weights: np.ndarray
    coverage: np.ndarray


def project_points(vertices: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(N, 3) camera-frame points -> (N, 2) pixel coordinates (u, v); z must be > 0."""
    z = vertices[:, 2]
    return np.stack(
        [
            intrinsics.fx * vertices[:, 0] / z + intrinsics.cx,
            intrinsics.fy * vertices[:, 1] / z + intrinsics.cy,
        ],
        axis=1,
    )


def _edge_coefficients(uv: np.ndarray):
    """Per triangle (F, 3, 2) corners -> (F, 3, 3) coefficients (a, b, c) with
    ``b_k(u, v) = a u + b v + c`` the normalised barycentric weight of corner k, and the signed
    doubled area (F,)."""
    u0, v0 = uv[:, 0, 0], uv[:, 0, 1]
    u1, v1 = uv[:, 1, 0], uv[:, 1, 1]
    u2, v2 = uv[:, 2, 0], uv[:, 2, 1]
    area2 = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
    safe = np.where(np.abs(area2) > 1e-12, area2, 1.0)
    # E_k(p) for the edge opposite corner k: E_0 uses (p1, p2), E_1 (p2, p0), E_2 (p0, p1).
    coeffs = np.empty((uv.shape[0], 3, 3))
    for k, (ua, va, ub, vb) in enumerate(((u1, v1, u2, v2), (u2, v2, u0, v0), (u0, v0, u1, v1))):
        # E(p) = (ub - ua)(pv - va) - (vb - va)(pu - ua)
        coeffs[:, k, 0] = -(vb - va) / safe
        coeffs[:, k, 1] = (ub - ua) / safe
        coeffs[:, k, 2] = ((vb - va) * ua - (ub - ua) * va) / safe
    return coeffs, area2


def rasterize(
    vertices: np.ndarray,
    faces: np.ndarray,
    intrinsics: Intrinsics,
    groups: np.ndarray | None = None,
    n_groups: int = 0,
    near: float = 0.05,
) -> Fragments:
    """Renders the visible face, depth and barycentric weights of every pixel.

    Args:
      vertices: (N, 3) vertices in the camera frame.
      faces: (F, 3) vertex indices.
      intrinsics: camera and image size.
      groups: optional (F,) int group id per face (-1: none), e.g. the vehicle instance; the
        unoccluded coverage of each group 0..n_groups-1 is returned in ``Fragments.coverage``.
      n_groups: number of groups.
      near: faces with any corner at ``z < near`` are not drawn.
    """
    width, height = int(intrinsics.width), int(intrinsics.height)
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n_pixels = width * height
    face_buffer = np.full(n_pixels, -1, dtype=np.int32)
    inv_depth = np.zeros(n_pixels, dtype=np.float32)
    coverage = np.zeros((n_groups, n_pixels), dtype=bool)
    empty = Fragments(
        face_buffer.reshape(height, width),
        np.full((height, width), np.inf, dtype=np.float32),
        np.zeros((height, width, 3), dtype=np.float32),
        coverage.reshape(n_groups, height, width),
    )
    if faces.shape[0] == 0:
        return empty

    z = vertices[:, 2]
    safe_z = np.where(z > near, z, 1.0)
    uv_all = np.stack(
        [
            intrinsics.fx * vertices[:, 0] / safe_z + intrinsics.cx,
            intrinsics.fy * vertices[:, 1] / safe_z + intrinsics.cy,
        ],
        axis=1,
    )
    face_z = z[faces]
    uv = uv_all[faces]  # (F, 3, 2)
    x0 = np.ceil(uv[..., 0].min(axis=1))
    x1 = np.floor(uv[..., 0].max(axis=1))
    y0 = np.ceil(uv[..., 1].min(axis=1))
    y1 = np.floor(uv[..., 1].max(axis=1))
    x0, y0 = np.maximum(x0, 0), np.maximum(y0, 0)
    x1, y1 = np.minimum(x1, width - 1), np.minimum(y1, height - 1)
    coeffs, area2 = _edge_coefficients(uv)
    keep = (
        np.all(face_z > near, axis=1)
        & (x1 >= x0)
        & (y1 >= y0)
        & (np.abs(area2) > 1e-9)
        & np.all(np.isfinite(uv.reshape(-1, 6)), axis=1)
    )
    ids = np.nonzero(keep)[0]
    if ids.size == 0:
        return empty
    # scanlines: one (triangle, row) pair per bounding-box row; the covered span of each row
    # follows from the three barycentric half-planes b_k(u, v) = A_k u + B_k v + C_k >= 0
    y0i = y0[ids].astype(np.int64)
    n_rows = y1[ids].astype(np.int64) - y0i + 1
    row_tri = np.repeat(np.arange(ids.size), n_rows)
    first_row = np.cumsum(n_rows) - n_rows
    row_y = (y0i[row_tri] + np.arange(row_tri.size) - first_row[row_tri]).astype(np.float64)
    c = coeffs[ids][row_tri]  # (R, 3, 3)
    lower = np.full(row_tri.size, -np.inf)
    upper = np.full(row_tri.size, np.inf)
    alive = np.ones(row_tri.size, dtype=bool)
    eps = 1e-7
    for k in range(3):
        a = c[:, k, 0]
        rest = c[:, k, 1] * row_y + c[:, k, 2] + eps  # a u + rest >= 0
        positive, negative = a > 1e-12, a < -1e-12
        bound = -rest / np.where(positive | negative, a, 1.0)
        lower = np.where(positive, np.maximum(lower, bound), lower)
        upper = np.where(negative, np.minimum(upper, bound), upper)
        alive &= positive | negative | (rest >= 0)
    x_lo = np.maximum(np.ceil(np.maximum(lower, x0[ids][row_tri])), 0)
    x_hi = np.minimum(np.floor(np.minimum(upper, x1[ids][row_tri])), width - 1)
    span = np.where(alive & (x_hi >= x_lo), x_hi - x_lo + 1, 0).astype(np.int64)
    total = int(span.sum())
    frag_pixels = []
    if total:
        # 1/z along a row is affine in u: slope sum_k A_k / z_k, intercept sum_k (B_k v + C_k) / z_k
        inv_z = 1.0 / face_z[ids][row_tri]  # (R, 3)
        slope = np.einsum("rk,rk->r", c[:, :, 0], inv_z)
        intercept = np.einsum("rk,rk->r", c[:, :, 1] * row_y[:, None] + c[:, :, 2], inv_z)
        # int32 / float32 from here on: fragments are the largest arrays of a frame
        frag_row = np.repeat(np.arange(row_tri.size, dtype=np.int32), span)
        start = (np.cumsum(span) - span - x_lo).astype(np.int32)  # u = x_lo + (i - start)
        u = np.arange(total, dtype=np.int32) - start[frag_row]
        row_pixel = (row_y.astype(np.int32) * width)[frag_row]
        frag_pixels = [row_pixel + u]
        # 1/z relative to the row's first pixel keeps float32 exact enough
        first = (slope * x_lo + intercept).astype(np.float32)
        offset_u = (u - x_lo.astype(np.int32)[frag_row]).astype(np.float32)
        frag_inv = [first[frag_row] + slope.astype(np.float32)[frag_row] * offset_u]
        frag_face = [ids.astype(np.int32)[row_tri[frag_row]]]
    if not frag_pixels:
        return empty
    pixels = np.concatenate(frag_pixels)
    inv_all = np.concatenate(frag_inv)
    face_all = np.concatenate(frag_face).astype(np.int32)
    np.maximum.at(inv_depth, pixels, inv_all)
    winners = inv_all >= inv_depth[pixels]
    face_buffer[pixels[winners]] = face_all[winners]
    if groups is not None and n_groups:
        g = np.asarray(groups, dtype=np.int64)[face_all]
        in_group = g >= 0
        coverage[g[in_group], pixels[in_group]] = True

    drawn = np.flatnonzero(face_buffer >= 0)
    weights = np.zeros((n_pixels, 3), dtype=np.float32)
    depth = np.full(n_pixels, np.inf, dtype=np.float32)
    if drawn.size:
        # b_k(p) = A_k (u - u_0) + B_k (v - v_0) + [k == 0]: relative to corner 0, exact in float32;
        # one gather of a per-face table (A_k, B_k, u_0, v_0, 1/z_k)
        table = np.concatenate(
            [coeffs[:, :, 0], coeffs[:, :, 1], uv[:, 0, :], 1.0 / face_z], axis=1
        ).astype(np.float32)
        per_pixel = np.take(table, face_buffer[drawn], axis=0)  # (P, 11)
        du = (drawn % width).astype(np.float32) - per_pixel[:, 6]
        dv = (drawn // width).astype(np.float32) - per_pixel[:, 7]
        screen = per_pixel[:, 0:3] * du[:, None] + per_pixel[:, 3:6] * dv[:, None]
        screen[:, 0] += 1.0
        np.clip(screen, 0.0, 1.0, out=screen)
        persp = screen * per_pixel[:, 8:11]
        total = persp[:, 0] + persp[:, 1] + persp[:, 2]  # (explicit: small-axis sums are slow)
        total = np.where(total > 0, total, np.float32(1.0))
        weights[drawn] = persp / total[:, None]
        depth[drawn] = 1.0 / total
    return Fragments(
        face_buffer.reshape(height, width),
        depth.reshape(height, width),
        weights.reshape(height, width, 3),
        coverage.reshape(n_groups, height, width),
    )


def interpolate(fragments: Fragments, faces: np.ndarray, attributes: np.ndarray) -> np.ndarray:
    """Perspective-correct per-pixel interpolation of per-vertex ``attributes`` (N, C) ->
    (H, W, C); zeros where nothing was drawn."""
    faces = np.asarray(faces, dtype=np.int64)
    attributes = np.asarray(attributes)
    height, width = fragments.face.shape
    out = np.zeros((height * width, attributes.shape[1]), dtype=np.float32)
    flat = fragments.face.reshape(-1)
    drawn = np.flatnonzero(flat >= 0)
    if drawn.size:
        corner_ids = faces[flat[drawn]]  # (P, 3)
        w = fragments.weights.reshape(-1, 3)[drawn]
        acc = w[:, 0:1] * attributes[corner_ids[:, 0]]
        acc += w[:, 1:2] * attributes[corner_ids[:, 1]]
        acc += w[:, 2:3] * attributes[corner_ids[:, 2]]
        out[drawn] = acc
    return out.reshape(height, width, attributes.shape[1])
