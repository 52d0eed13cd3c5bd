"""The 3D point cloud of the reference image (paper, "Overview" and "3D likelihood").

Every pixel of the left image with a valid disparity ``d`` is triangulated into the camera frame C
(:func:`vehrecon_jax.geometry.camera.triangulate`: ``Z = f B / d``, ``X = (u - c_x) Z / f``,
``Y = (v - c_y) Z / f``; pixel centres at integer coordinates, as in KITTI's disparity maps).
Each point carries its depth uncertainty from first-order error propagation
(:func:`vehrecon_jax.geometry.camera.depth_sigma`: ``sigma_Z = Z^2 sigma_disp / (f B)``,
sigma_disp = 1 px in the paper) and its pixel, so that an instance mask selects its points through
:meth:`PointCloud.indices_in_mask`.

Host-side NumPy: this runs once per frame before any jitted stage.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig, depth_sigma, triangulate


class PointCloud(NamedTuple):
    """Points of the valid pixels, in row-major pixel order.

    Attributes:
      points: (N, 3) float32, camera frame C, metres.
      sigma: (N,) float32 depth sigma in metres (paper's sigma_x).
      pixels: (N, 2) int32 (u, v) of each point in the left image.
      disparity: (N,) float32 disparity in pixels.
      index_map: (H, W) int32, the point index of every pixel, -1 where no point.
    """

    points: np.ndarray
    sigma: np.ndarray
    pixels: np.ndarray
    disparity: np.ndarray
    index_map: np.ndarray

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.index_map.shape

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def indices_in_mask(self, mask: np.ndarray) -> np.ndarray:
        """Indices of the points whose pixel lies in ``mask`` ((H, W) bool); may be empty."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.index_map.shape:
            raise InputError(
                "mask", f"shape {mask.shape} differs from the image {self.index_map.shape}"
            )
        indices = self.index_map[mask]
        return indices[indices >= 0]

    def subset(self, indices: np.ndarray) -> PointCloud:
        """The points at ``indices`` (index_map updated so that it points into the subset)."""
        indices = np.asarray(indices, dtype=np.int64)
        index_map = np.full(self.index_map.shape, -1, dtype=np.int32)
        pixels = self.pixels[indices]
        index_map[pixels[:, 1], pixels[:, 0]] = np.arange(indices.size, dtype=np.int32)
        return PointCloud(
            self.points[indices], self.sigma[indices], pixels, self.disparity[indices], index_map
        )


def point_cloud_from_disparity(
    disparity: np.ndarray,
    rig: StereoRig,
    sigma_disparity_px: float = 1.0,
    max_depth_m: float = np.inf,
    source: str = "disparity",
) -> PointCloud:
    """Triangulates every valid pixel (finite, positive disparity, depth <= ``max_depth_m``).

    Raises:
      InputError: ``disparity`` is not 2-D, or no pixel is valid (all-NaN or all-zero maps) -- a
        frame without any stereo point cannot be reconstructed, and the message says so.
    """
    disparity = np.asarray(disparity, dtype=np.float32)
    if disparity.ndim != 2:
        raise InputError(source, f"expected an (H, W) disparity map, got shape {disparity.shape}")
    min_disparity = rig.fx * rig.baseline / max_depth_m if np.isfinite(max_depth_m) else 0.0
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(disparity) & (disparity > max(min_disparity, 0.0))
    n_valid = int(valid.sum())
    if n_valid == 0:
        raise InputError(
            source,
            "no valid disparity (all NaN / <= 0"
            + (f" or farther than {max_depth_m:g} m)" if np.isfinite(max_depth_m) else ")"),
        )
    v, u = np.nonzero(valid)
    d = disparity[v, u]
    # NumPy inputs keep triangulate on the host in float64 (no per-shape compilation)
    points = triangulate(rig, u.astype(np.float64), v.astype(np.float64), d.astype(np.float64))
    z = points[:, 2]
    points = points.astype(np.float32)
    sigma = np.asarray(depth_sigma(rig, z, sigma_disparity_px))
    index_map = np.full(disparity.shape, -1, dtype=np.int32)
    index_map[v, u] = np.arange(n_valid, dtype=np.int32)
    return PointCloud(
        points=points,
        sigma=sigma.astype(np.float32),
        pixels=np.stack([u, v], axis=1).astype(np.int32),
        disparity=d,
        index_map=index_map,
    )
