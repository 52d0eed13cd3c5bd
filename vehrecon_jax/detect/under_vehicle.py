"""Ground seen under a detected vehicle is no evidence that its footprint is free.

The position prior (paper Eq. Efree, :mod:`vehrecon_jax.energy.freespace`) penalises the overlap
of the model's ground box M_B with free space, and the free-space grid calls a cell free when
ground points fall in it (:mod:`vehrecon_jax.stereo.freespace`). But a car has ground clearance:
between its wheels, under its sills and overhangs the camera sees the road *inside* the car's
footprint, and so do the matcher and the lidar-based ground truth. Measured on KITTI 2015
000046 (a white hatchback crossing at 13 m): with the ground-truth disparity, 589 ground points
lie inside the car's true box, free cells up to 0.7 m behind the visible side, and the position
prior at the true pose is 1.25 against 0.32 at a box turned 100 degrees and pushed 1.5 m away
from it (``docs/pipeline/README.md``).

A ground point whose viewing ray passes under the vehicle is seen *behind* the vehicle's near
surface in its own image column: inside the detection's box, at a disparity not larger than
that of the vehicle's nearest points in the column. Such a point only proves that the space
just above the road is free, which any vehicle with ground clearance leaves free, so it is
removed from the counts of the grid the position prior reads (:func:`ground_under_vehicles`,
:func:`vehrecon_jax.stereo.freespace.grid_without`, which subtracts their counts from the grid
the layout built, so the frame's grid is binned once). Ground in front of the vehicle (nearer
than its surface in the column) and ground outside the box are kept, as is every object point.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.stereo.ground_plane import GROUND, OBJECT
from vehrecon_jax.stereo.pointcloud import PointCloud

#: Half-width (px) of the column band whose vehicle points give a column's near disparity.
COLUMN_BAND_PX = 4

#: Percentile of the band's vehicle-point disparities taken as the near surface (robust to the
#: few points nearer than the vehicle that stereo noise puts into a mask).
NEAR_PERCENTILE = 90.0


def ground_under_vehicle(
    cloud: PointCloud,
    labels: np.ndarray,
    detection: Detection,
    image_shape: tuple[int, int],
    tolerance_px: float = 1.0,
    tolerance_m: float = 0.25,
) -> np.ndarray:
    """Indices of the ground points seen under (behind the near surface of) one detection.

    Args:
      cloud: the frame's points; ``labels`` their GROUND / OBJECT / IGNORED classes.
      detection: the vehicle: its box bounds the search, the OBJECT points of its mask (or box)
        give the near surface per image column.
      tolerance_px, tolerance_m: a ground point counts as behind the surface when its disparity
        is below the column's near disparity d plus the smaller of ``tolerance_px`` (the
        matcher's disparity sigma) and the disparity step of ``tolerance_m`` in depth at d
        (``d^2 tolerance_m / (f b)``): one pixel is 0.6 m of depth at 15 m and 2.4 m at 30 m,
        which would clear real free space in front of distant vehicles.
    """
    labels = np.asarray(labels)
    vehicle = cloud.indices_in_mask(detection.mask_or_box(image_shape))
    vehicle = vehicle[labels[vehicle] == OBJECT]
    if vehicle.size == 0:
        return np.zeros(0, dtype=np.int64)
    u0, v0, u1, v1 = detection.box
    col_lo, col_hi = int(np.floor(u0)), int(np.ceil(u1))
    n_cols = col_hi - col_lo + 1
    # near disparity per column: a high percentile over the band of columns around it
    vehicle_u = cloud.pixels[vehicle, 0] - col_lo
    vehicle_d = cloud.disparity[vehicle]
    near = np.full(n_cols, np.nan)
    order = np.argsort(vehicle_u, kind="stable")
    vehicle_u, vehicle_d = vehicle_u[order], vehicle_d[order]
    starts = np.searchsorted(vehicle_u, np.arange(n_cols) - COLUMN_BAND_PX, side="left")
    stops = np.searchsorted(vehicle_u, np.arange(n_cols) + COLUMN_BAND_PX, side="right")
    for column, (start, stop) in enumerate(zip(starts, stops, strict=True)):
        if stop > start:
            near[column] = np.percentile(vehicle_d[start:stop], NEAR_PERCENTILE)
    ground = np.flatnonzero(labels == GROUND)
    u, v = cloud.pixels[ground, 0], cloud.pixels[ground, 1]
    ground = ground[(u >= u0) & (u <= u1) & (v >= v0) & (v <= v1)]
    if ground.size == 0:
        return ground.astype(np.int64)
    column_near = near[cloud.pixels[ground, 0] - col_lo]
    focal_baseline = _focal_baseline(cloud)
    tolerance = np.minimum(tolerance_px, column_near**2 * tolerance_m / focal_baseline)
    behind = np.isfinite(column_near) & (cloud.disparity[ground] <= column_near + tolerance)
    return ground[behind].astype(np.int64)


def _focal_baseline(cloud: PointCloud) -> float:
    """f b of the rig, from the cloud itself (Z = f b / d for every point)."""
    valid = cloud.disparity > 0
    return float(np.median(cloud.points[valid, 2] * cloud.disparity[valid]))


def ground_under_vehicles(
    cloud: PointCloud,
    labels: np.ndarray,
    detections: Sequence[Detection],
    image_shape: tuple[int, int],
    tolerance_px: float = 1.0,
    tolerance_m: float = 0.25,
) -> np.ndarray:
    """Sorted unique indices of the ground points seen under any of ``detections``."""
    found = [
        ground_under_vehicle(cloud, labels, d, image_shape, tolerance_px, tolerance_m)
        for d in detections
    ]
    return np.unique(np.concatenate(found)) if found else np.zeros(0, dtype=np.int64)
