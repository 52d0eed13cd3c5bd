"""Training targets of the keypoint/wireframe branch.

- Keypoint heatmap of appearance keypoint c (paper, "Keypoint/Wireframe branch"): a Gaussian blob
  ``H^c(p) = exp(-|p - p_c|^2 / (2 s^2))`` around the keypoint's crop position ``p_c`` if the
  keypoint is visible, else all zeros. Built on the fly from the keypoint coordinates (cheap, and
  the flip augmentation then only has to move coordinates).
- Wireframe map of side w: ``exp(-d(p)^2 / (2 s_w^2))`` with ``d`` the distance of pixel p to the
  nearest *visible* part of an edge of that side (the same closed form as the blurred wireframe
  image of the wireframe likelihood, docs/conventions.md), built once per crop by drawing the
  visible edge pieces and a distance transform.

``s`` and ``s_w`` are in output pixels (``CNNConfig.keypoint_sigma`` / ``wireframe_sigma`` times
the crop size).
"""

from __future__ import annotations

import cv2
import jax.numpy as jnp
import numpy as np


def keypoint_heatmaps(keypoints, visible, size: int, sigma_px: float) -> jnp.ndarray:
    """(B, S, S, C_A) Gaussian blobs from (B, C_A, 2) normalised (x, y) and (B, C_A) visibility.

    Normalised coordinate x in [0, 1] maps to crop pixel ``x S - 1/2`` (crop convention of
    :mod:`vehrecon_jax.cnn.crops`).
    """
    centres = (jnp.arange(size) + 0.5) / size  # pixel centres, normalised
    dx = (centres[None, None, :] - keypoints[..., 0:1]) * size  # (B, C, S)
    dy = (centres[None, None, :] - keypoints[..., 1:2]) * size
    gx = jnp.exp(-(dx**2) / (2 * sigma_px**2))
    gy = jnp.exp(-(dy**2) / (2 * sigma_px**2))
    maps = gy[:, :, :, None] * gx[:, :, None, :] * visible[:, :, None, None]  # (B, C, S, S)
    return jnp.moveaxis(maps, 1, -1)


def wireframe_map(segments_xy: list[np.ndarray], size: int, sigma_px: float) -> np.ndarray:
    """(S, S) float32 map ``exp(-d^2 / 2 s^2)`` of polylines given in crop pixel coordinates.

    ``segments_xy``: list of (n, 2) polylines (x, y), pixel centres at integers. Drawn with
    anti-aliasing off at 4x resolution for sub-pixel accuracy, then distance-transformed.
    """
    scale = 4
    canvas = np.full((size * scale, size * scale), 255, dtype=np.uint8)
    drew = False
    for line in segments_xy:
        if len(line) < 2:
            continue
        pts = np.round((np.asarray(line) + 0.5) * scale - 0.5).astype(np.int32)
        cv2.polylines(canvas, [pts.reshape(-1, 1, 2)], False, 0, 1)
        drew = True
    if not drew:
        return np.zeros((size, size), dtype=np.float32)
    distance = cv2.distanceTransform(canvas, cv2.DIST_L2, 5) / scale
    small = cv2.resize(distance, (size, size), interpolation=cv2.INTER_AREA)
    return np.exp(-(small**2) / (2 * sigma_px**2)).astype(np.float32)
