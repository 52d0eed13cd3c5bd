"""Image <-> heatmap coordinates and bilinear sampling of heatmaps.

A heatmap of shape (h, w) covers the image rectangle ``box = (u0, v0, u1, v1)`` uniformly (see
:mod:`vehrecon_jax.energy.observation`): heatmap pixel ``(r, c)`` is centred at
``u = u0 + (c + 1/2) (u1 - u0) / w``, ``v = v0 + (r + 1/2) (v1 - v0) / h``. In heatmap
coordinates ``x = (u - u0) w / (u1 - u0) - 1/2`` (likewise ``y``) pixel centres are integers.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def image_to_heatmap(uv: jnp.ndarray, box: jnp.ndarray, shape: tuple[int, int]) -> jnp.ndarray:
    """(..., 2) image coordinates (u, v) -> (..., 2) heatmap coordinates (x, y)."""
    h, w = shape
    x = (uv[..., 0] - box[0]) * (w / (box[2] - box[0])) - 0.5
    y = (uv[..., 1] - box[1]) * (h / (box[3] - box[1])) - 0.5
    return jnp.stack([x, y], axis=-1)


def heatmap_pixel_centres(box: jnp.ndarray, shape: tuple[int, int]) -> jnp.ndarray:
    """(h, w, 2) image coordinates (u, v) of the centres of a heatmap's pixels."""
    h, w = shape
    u = box[0] + (jnp.arange(w) + 0.5) * ((box[2] - box[0]) / w)
    v = box[1] + (jnp.arange(h) + 0.5) * ((box[3] - box[1]) / h)
    return jnp.stack(jnp.meshgrid(u, v, indexing="xy"), axis=-1)


def bilinear_sample(heatmap: jnp.ndarray, xy: jnp.ndarray) -> jnp.ndarray:
    """Bilinear interpolation of ``heatmap`` (h, w) at heatmap coordinates ``xy`` (..., 2).

    Outside the heatmap the values are 0 (no evidence), blending linearly into the border
    pixels within half a pixel of the border. Differentiable in ``xy`` (piecewise linear).
    """
    h, w = heatmap.shape
    # clamp far-away coordinates (e.g. of points behind the camera) before the integer cast
    x = jnp.clip(xy[..., 0], -2.0, w + 1.0)
    y = jnp.clip(xy[..., 1], -2.0, h + 1.0)
    x0, y0 = jnp.floor(x), jnp.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(jnp.int32), y0.astype(jnp.int32)

    def at(col, row):
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        value = heatmap[jnp.clip(row, 0, h - 1), jnp.clip(col, 0, w - 1)]
        return jnp.where(inside, value, 0.0)

    top = (1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)
    bottom = (1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1)
    return (1 - fy) * top + fy * bottom


def pad_heatmaps(keypoint_heatmaps, wireframe_heatmaps, heatmap_boxes, margin: int):
    """Zeros ``margin`` heatmap pixels wide around every heatmap; the boxes grow to match.

    Beyond the paper. The CNN sees only its crop, so its heatmaps say nothing outside the
    detection box, and the wireframe likelihood's Bhattacharyya coefficient, summed over the
    heatmap's pixels only, does not see model edges that leave the box: a model drawn too large
    loses nothing for its parts outside. With a zero margin those parts count against it (the
    box holds the whole visible vehicle, so no edge should lie outside). The pixel size and the
    positions of the original pixel centres are unchanged, so bilinear keypoint samples inside
    the original heatmap keep their values.

    Args:
      keypoint_heatmaps: (2, C_A, h, w); wireframe_heatmaps: (2, 4, h, w).
      heatmap_boxes: (2, 4) the image boxes the heatmaps cover.
      margin: pixels added on every side (0: unchanged).
    Returns:
      (keypoint (2, C_A, h + 2m, w + 2m), wireframe (2, 4, h + 2m, w + 2m), boxes (2, 4)),
      NumPy arrays.
    """
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    keypoint_heatmaps = np.asarray(keypoint_heatmaps)
    wireframe_heatmaps = np.asarray(wireframe_heatmaps)
    boxes = np.asarray(heatmap_boxes, dtype=np.float64)
    if margin == 0:
        return keypoint_heatmaps, wireframe_heatmaps, boxes
    width = ((0, 0), (0, 0), (margin, margin), (margin, margin))
    h, w = keypoint_heatmaps.shape[-2:]
    pixel_u = (boxes[:, 2] - boxes[:, 0]) / w
    pixel_v = (boxes[:, 3] - boxes[:, 1]) / h
    grow = margin * np.stack([-pixel_u, -pixel_v, pixel_u, pixel_v], axis=1)
    return np.pad(keypoint_heatmaps, width), np.pad(wireframe_heatmaps, width), boxes + grow
