"""Per-vehicle stereo observations from a detection (paper, "Detection of vehicles"):
the points X_v of the mask's pixels, the left box ^l B and the right box ^r B.

Steps, for one instance mask:

1. X_v candidates: the points of the mask's pixels (:meth:`PointCloud.indices_in_mask`).
2. Leak removal: a mask edge rarely fits the car exactly, so road pixels below the car and
   background pixels beside it leak in. Ground points and points below the plane are dropped
   (only OBJECT points of :mod:`~vehrecon_jax.stereo.ground_plane` are kept); the rest are put in
   a bird's-eye occupancy grid (cells of ``vehicle_cluster_cell_m``, 8-connected) and only the
   connected component with the most points is kept: background seen past the car's edge lies
   metres behind it and forms components of its own.
3. Subsampling (optional): if more than ``max_vehicle_points`` remain, a voxel grid keeps one
   point per voxel (the first in pixel order; its own sigma and pixel are kept), with the voxel
   edge grown by 25 % until the count fits. Voxels even out the density, which falls with Z^2.
4. Right box: rectified images share rows, so ^r B has the left box's rows; its columns are the
   left box's columns shifted by the disparity of the car at its left and right ends (median
   disparity of the kept points in the outer 10 % of their column range).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage

from vehrecon_jax.config import SceneConfig
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.stereo.ground_plane import OBJECT, GroundPlaneFit
from vehrecon_jax.stereo.pointcloud import PointCloud

DEFAULT_SCENE = SceneConfig()  # frozen, so a shared default is safe


class NoVehiclePoints(InputError):
    """A detection without usable stereo points (empty mask, no valid disparity in it, or only
    ground). Callers reconstructing a whole frame catch it and skip that detection."""


class VehicleObservation(NamedTuple):
    """Stereo part of the observation vector o_det = (X_v, ^l B, ^r B).

    Attributes:
      points: (P, 3) float32, X_v in C.
      sigma: (P,) float32 depth sigma of each point (sigma_x of the 3D likelihood).
      pixels: (P, 2) int32 (u, v) in the left image.
      left_box, right_box: (4,) float32 (x1, y1, x2, y2) in the left / right image.
      n_mask_points: points the mask held before leak removal and subsampling.
    """

    points: np.ndarray
    sigma: np.ndarray
    pixels: np.ndarray
    left_box: np.ndarray
    right_box: np.ndarray
    n_mask_points: int


def largest_bev_component(xy: np.ndarray, cell_m: float) -> np.ndarray:
    """Boolean (N,) selecting the points of the 8-connected bird's-eye component with the most
    points (cells of ``cell_m``)."""
    if xy.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    cell = np.floor((xy - xy.min(axis=0)) / cell_m).astype(np.int64)
    shape = tuple(cell.max(axis=0) + 1)
    occupied = np.zeros(shape, dtype=bool)
    occupied[cell[:, 0], cell[:, 1]] = True
    components, _ = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
    point_component = components[cell[:, 0], cell[:, 1]]
    best = np.argmax(np.bincount(point_component)[1:]) + 1
    return point_component == best


def voxel_subsample(points: np.ndarray, max_points: int, voxel_m: float = 0.05) -> np.ndarray:
    """Indices of at most ``max_points`` points, one per voxel (first in order), growing the voxel
    edge by 25 % until they fit. Returns all indices when there are few enough points."""
    n = points.shape[0]
    if n <= max_points:
        return np.arange(n)
    while True:
        keys = np.floor(points / voxel_m).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        if first.size <= max_points:
            return np.sort(first)
        voxel_m *= 1.25


def right_box_from_disparity(left_box, pixels: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """^r B: the rows of ^l B, columns shifted by the disparity at the car's two ends."""
    left_box = np.asarray(left_box, dtype=np.float64)
    u = pixels[:, 0].astype(np.float64)
    span = max(u.max() - u.min(), 1.0)
    d_left = np.median(disparity[u <= u.min() + 0.1 * span])
    d_right = np.median(disparity[u >= u.max() - 0.1 * span])
    return np.array(
        [left_box[0] - d_left, left_box[1], left_box[2] - d_right, left_box[3]], dtype=np.float32
    )


def extract_vehicle_points(
    cloud: PointCloud,
    ground: GroundPlaneFit,
    frame: GroundFrame,
    mask: np.ndarray,
    left_box,
    config: SceneConfig = DEFAULT_SCENE,
    source: str = "detection",
) -> VehicleObservation:
    """X_v, ^l B and ^r B of one detection (steps in the module doc).

    Raises:
      NoVehiclePoints: the mask is empty, none of its pixels has a valid disparity, or all its
        points are ground points.
    """
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise NoVehiclePoints(source, "mask is empty")
    indices = cloud.indices_in_mask(mask)
    if indices.size == 0:
        raise NoVehiclePoints(
            source, f"none of the mask's {int(mask.sum())} pixels has a valid disparity"
        )
    n_mask_points = int(indices.size)
    indices = indices[ground.labels[indices] == OBJECT]
    if indices.size == 0:
        raise NoVehiclePoints(
            source, f"all {n_mask_points} points of the mask are ground or below it"
        )
    xy = frame.to_ground(cloud.points[indices].astype(np.float64))[:, :2]
    indices = indices[largest_bev_component(xy, config.vehicle_cluster_cell_m)]
    indices = indices[voxel_subsample(cloud.points[indices], config.max_vehicle_points)]
    pixels = cloud.pixels[indices]
    left_box = np.asarray(left_box, dtype=np.float32)
    return VehicleObservation(
        points=cloud.points[indices],
        sigma=cloud.sigma[indices],
        pixels=pixels,
        left_box=left_box,
        right_box=right_box_from_disparity(left_box, pixels, cloud.disparity[indices]),
        n_mask_points=n_mask_points,
    )
