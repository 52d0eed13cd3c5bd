"""The optional fourth input channel of the CNN: the crop of the frame's own disparity map.

Beyond the paper (its network sees RGB only). The stereo pair the method needs anyway gives each
detection a disparity crop beside its RGB crop; what it adds is the 3D shape of what is seen,
which colour renders and real photographs share better than appearance does. The channel is
made distance-free, so that one network serves cars at 5 m and at 50 m:

    Z(u, v) = f b / d(u, v)                                (depth of a valid disparity d > 0)
    Z_0     = median of Z over the valid pixels of the box
    D(u, v) = clip((Z(u, v) - Z_0) / R, -1, 1)             (R = ``depth_range_m``, 2.5 m)

``D`` is 0 where the disparity is invalid (NaN or <= 0: no evidence either way) and at the
median depth; -1 is anything at least R in front of it (an occluder), +1 at least R behind (the
background). The map is computed at full resolution and bilinearly resized with the box like the
RGB crop (:func:`vehrecon_jax.cnn.crops.crop_and_resize`). For the right crop the pipeline uses
the left image's map at the left box: the two boxes show the same surface from views 0.54 m
apart.

Encoded for storage and the network input as ``(D + 1) / 2`` in [0, 1] (``uint8`` in the
shards: ``round(255 (D + 1) / 2)``); :func:`vehrecon_jax.cnn.model.preprocess` maps it back to
``D``.
"""

from __future__ import annotations

import numpy as np

from vehrecon_jax.cnn.crops import crop_and_resize

#: R of the module doc: depth offset (metres) that saturates the channel.
DEPTH_RANGE_M = 2.5


def depth_from_disparity(disparity: np.ndarray, focal_baseline: float) -> np.ndarray:
    """(H, W) depth ``f b / d`` in metres, NaN where ``d`` is not a finite positive number."""
    d = np.asarray(disparity, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    return np.where(valid, focal_baseline / np.where(valid, d, 1.0), np.nan)


def relative_depth_crop(
    depth: np.ndarray, box, size: int, depth_range_m: float = DEPTH_RANGE_M
) -> np.ndarray:
    """(size, size) channel ``D`` in [-1, 1] of the module doc for one box.

    Args:
      depth: (H, W) metres, NaN invalid (:func:`depth_from_disparity`).
      box: (x0, y0, x1, y1) in the continuous image coordinates of
        :func:`~vehrecon_jax.cnn.crops.crop_and_resize` (pixel centres at integers + 0.5).
    """
    h, w = depth.shape
    x0, y0, x1, y1 = (float(v) for v in box)
    u0, u1 = int(np.clip(np.floor(x0), 0, w - 1)), int(np.clip(np.ceil(x1), 1, w))
    v0, v1 = int(np.clip(np.floor(y0), 0, h - 1)), int(np.clip(np.ceil(y1), 1, h))
    window = depth[v0:v1, u0:u1]
    valid = window[np.isfinite(window)]
    median = float(np.median(valid)) if valid.size else np.nan
    if not np.isfinite(median):
        return np.zeros((size, size), np.float32)
    relative = np.clip((depth - median) / depth_range_m, -1.0, 1.0)
    relative = np.where(np.isfinite(relative), relative, 0.0).astype(np.float32)
    return crop_and_resize(relative, box, size).astype(np.float32)  # (H, W) in, (S, S) out


def network_input(channel: np.ndarray) -> np.ndarray:
    """``D`` in [-1, 1] -> the network's input value ``(D + 1) / 2`` in [0, 1], float32."""
    return ((np.clip(channel, -1.0, 1.0) + 1.0) / 2.0).astype(np.float32)


def encode(channel: np.ndarray) -> np.ndarray:
    """``D`` in [-1, 1] -> uint8 ``round(255 (D + 1) / 2)`` (:func:`network_input` in bytes)."""
    return np.round(255.0 * network_input(channel)).astype(np.uint8)


def depth_crops(disparity, boxes, size: int, focal_baseline: float) -> np.ndarray:
    """(N, size, size) channels ``D`` of the boxes (N, 4) over one disparity map."""
    depth = depth_from_disparity(disparity, focal_baseline)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if not len(boxes):
        return np.zeros((0, size, size), np.float32)
    return np.stack([relative_depth_crop(depth, b, size) for b in boxes])
