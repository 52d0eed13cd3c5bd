"""Detection-box crops for the CNN, and the map between crop and image coordinates.

Coordinates follow :mod:`vehrecon_jax.energy.observation`: image pixel ``(col, row)`` has its
centre at ``(u, v) = (col, row)``; a box ``(u0, v0, u1, v1)`` is a continuous rectangle, and a crop
of ``S x S`` pixels covers it uniformly, crop pixel ``(r, c)`` having its centre at

    u = u0 + (c + 1/2) (u1 - u0) / S,    v = v0 + (r + 1/2) (v1 - v0) / S.

The crop is sampled there with bilinear interpolation (paper, "Input branch"; pixels outside the
image repeat the border). The same map turns heatmap pixels back into image coordinates, so the
heatmaps a network returns for a crop cover exactly the box they were cut from
(``Observation.heatmap_boxes``). A box of whole pixels ``[a, b)`` has edges ``a - 1/2, b - 1/2``.
"""

from __future__ import annotations

import cv2
import numpy as np


def pixel_range_box(col0: int, row0: int, col1: int, row1: int) -> np.ndarray:
    """Box of the pixels ``[col0, col1) x [row0, row1)``: ``(col0 - 1/2, row0 - 1/2, ...)``."""
    return np.array([col0 - 0.5, row0 - 0.5, col1 - 0.5, row1 - 0.5], dtype=np.float64)


def crop_sample_grid(box, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(size,) u and (size,) v of the crop pixel centres in image coordinates."""
    u0, v0, u1, v1 = (float(x) for x in box)
    centres = (np.arange(size) + 0.5) / size
    return u0 + centres * (u1 - u0), v0 + centres * (v1 - v0)


def crop_and_resize(image: np.ndarray, box, size: int) -> np.ndarray:
    """(size, size, C) bilinear crop of ``image`` (H, W, C) over ``box``; dtype kept."""
    us, vs = crop_sample_grid(box, size)
    map_x = np.broadcast_to(us[None, :], (size, size)).astype(np.float32)
    map_y = np.broadcast_to(vs[:, None], (size, size)).astype(np.float32)
    return cv2.remap(
        np.ascontiguousarray(image), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )


def image_to_crop(points_uv, box, size: int) -> np.ndarray:
    """Image (u, v) -> crop pixel coordinates (x, y) (pixel centres at integers)."""
    p = np.asarray(points_uv, dtype=np.float64)
    u0, v0, u1, v1 = (float(x) for x in box)
    x = (p[..., 0] - u0) / (u1 - u0) * size - 0.5
    y = (p[..., 1] - v0) / (v1 - v0) * size - 0.5
    return np.stack([x, y], axis=-1)


def crop_to_image(points_xy, box, size: int) -> np.ndarray:
    """Inverse of :func:`image_to_crop`."""
    p = np.asarray(points_xy, dtype=np.float64)
    u0, v0, u1, v1 = (float(x) for x in box)
    u = u0 + (p[..., 0] + 0.5) / size * (u1 - u0)
    v = v0 + (p[..., 1] + 0.5) / size * (v1 - v0)
    return np.stack([u, v], axis=-1)


def crop_affine(box, size: int) -> np.ndarray:
    """(2, 3) affine map crop pixel (x, y, 1) -> image (u, v)."""
    u0, v0, u1, v1 = (float(x) for x in box)
    su, sv = (u1 - u0) / size, (v1 - v0) / size
    return np.array([[su, 0.0, u0 + 0.5 * su], [0.0, sv, v0 + 0.5 * sv]])
