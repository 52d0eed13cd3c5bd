"""Overlap of rotated KITTI boxes: bird's-eye view (BEV) and 3D, as the devkit measures them.

A box is a row ``(x, y, z, h, w, l, rotation_y)`` of a KITTI label in the rectified camera
frame: ``(x, y, z)`` the centre of the bottom face (y points down), ``h, w, l`` height, width,
length, ``rotation_y`` the heading about the camera's y axis.

BEV (devkit ``groundBoxOverlap``): the footprint in the x-z plane is the rectangle with corners
``R(ry) (±l/2, ±w/2) + (x, z)``, ``R(ry) = [[cos ry, sin ry], [-sin ry, cos ry]]``; the overlap is
``area(A ∩ B) / area(A ∪ B)`` (criterion -1), or over the area of ``A`` (0) or ``B`` (1).

3D (devkit ``box3DOverlap``): the footprint intersection times the overlap of the height
intervals ``[y - h, y]``, ``V∩ = area(A ∩ B) * max(0, min(y_A, y_B) - max(y_A - h_A, y_B - h_B))``,
over ``V_A + V_B - V∩`` (or over one volume, as above).

The footprint intersection of two convex quadrilaterals is computed exactly by clipping one
with the four half-planes of the other (Sutherland-Hodgman) in float64; pairs whose
circumscribed circles do not meet are 0 without clipping. The tests check every figure against
shapely's polygon intersection on random box sets.
"""

from __future__ import annotations

import numpy as np

#: Column order of a box row.
BOX_COLUMNS = ("x", "y", "z", "h", "w", "l", "rotation_y")


def _as_boxes(boxes) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    return boxes


def bev_corners(boxes) -> np.ndarray:
    """(N, 4, 2) footprint corners ``(x, z)`` of (N, 7) boxes, counter-clockwise in (x, z)
    for positive ``l, w`` (the devkit's ``toPolygon`` order)."""
    boxes = _as_boxes(boxes)
    x, z, w, length, ry = boxes[:, 0], boxes[:, 2], boxes[:, 4], boxes[:, 5], boxes[:, 6]
    local = np.stack(
        [
            np.stack([length / 2, w / 2], -1),
            np.stack([length / 2, -w / 2], -1),
            np.stack([-length / 2, -w / 2], -1),
            np.stack([-length / 2, w / 2], -1),
        ],
        axis=1,
    )  # (N, 4, 2)
    c, s = np.cos(ry)[:, None], np.sin(ry)[:, None]
    gx = c * local[..., 0] + s * local[..., 1] + x[:, None]
    gz = -s * local[..., 0] + c * local[..., 1] + z[:, None]
    return np.stack([gx, gz], axis=-1)


def polygon_area(polygon: np.ndarray) -> float:
    """Unsigned area of a simple polygon (K, 2) (shoelace formula)."""
    if len(polygon) < 3:
        return 0.0
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _counter_clockwise(polygon: np.ndarray) -> np.ndarray:
    x, y = polygon[:, 0], polygon[:, 1]
    signed = np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))
    return polygon if signed >= 0 else polygon[::-1]


def convex_intersection(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """The intersection polygon of two convex polygons (Sutherland-Hodgman), (K, 2), K may be 0."""
    output = [tuple(p) for p in _counter_clockwise(np.asarray(subject, np.float64))]
    clip = _counter_clockwise(np.asarray(clip, np.float64))
    for k in range(len(clip)):
        if not output:
            break
        ax, ay = clip[k]
        bx, by = clip[(k + 1) % len(clip)]
        # inside: on the left of the directed edge a -> b (cross product >= 0)
        side = [(bx - ax) * (py - ay) - (by - ay) * (px - ax) for px, py in output]
        clipped = []
        for i in range(len(output)):
            j = (i + 1) % len(output)
            p, q = output[i], output[j]
            sp, sq = side[i], side[j]
            if sp >= 0:
                clipped.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                clipped.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
        output = clipped
    return np.array(output, dtype=np.float64).reshape(-1, 2)


def _footprint_intersections(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) footprint intersection areas of boxes ``a`` and ``b``."""
    corners_a, corners_b = bev_corners(a), bev_corners(b)
    radius_a = 0.5 * np.hypot(a[:, 4], a[:, 5])
    radius_b = 0.5 * np.hypot(b[:, 4], b[:, 5])
    centre_a = corners_a.mean(axis=1)
    centre_b = corners_b.mean(axis=1)
    gap = np.linalg.norm(centre_a[:, None, :] - centre_b[None, :, :], axis=-1)
    near = gap < radius_a[:, None] + radius_b[None, :]
    inter = np.zeros((len(a), len(b)))
    for i, j in zip(*np.nonzero(near), strict=True):
        inter[i, j] = polygon_area(convex_intersection(corners_a[i], corners_b[j]))
    return inter


def _ratio(inter: np.ndarray, size_a: np.ndarray, size_b: np.ndarray, criterion: int):
    if criterion == -1:
        denominator = size_a[:, None] + size_b[None, :] - inter
    elif criterion == 0:
        denominator = np.broadcast_to(size_a[:, None], inter.shape)
    elif criterion == 1:
        denominator = np.broadcast_to(size_b[None, :], inter.shape)
    else:
        raise ValueError(f"criterion must be -1, 0 or 1, got {criterion}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denominator > 0, inter / np.where(denominator > 0, denominator, 1.0), 0.0)


def bev_overlap(a, b, criterion: int = -1) -> np.ndarray:
    """(N, M) bird's-eye-view overlap of (N, 7) boxes ``a`` with (M, 7) boxes ``b``."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter = _footprint_intersections(a, b)
    return _ratio(inter, np.abs(a[:, 4] * a[:, 5]), np.abs(b[:, 4] * b[:, 5]), criterion)


def box3d_overlap(a, b, criterion: int = -1) -> np.ndarray:
    """(N, M) 3D overlap of (N, 7) boxes ``a`` with (M, 7) boxes ``b``."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter_area = _footprint_intersections(a, b)
    top = np.maximum(a[:, None, 1] - a[:, None, 3], b[None, :, 1] - b[None, :, 3])
    bottom = np.minimum(a[:, None, 1], b[None, :, 1])
    inter = inter_area * np.maximum(0.0, bottom - top)
    volume_a = np.abs(a[:, 3] * a[:, 4] * a[:, 5])
    volume_b = np.abs(b[:, 3] * b[:, 4] * b[:, 5])
    return _ratio(inter, volume_a, volume_b, criterion)
