"""Shape criteria (paper, "Evaluation criteria"; Tabs. "EvalShapeKITTI", "EvalShapeIcsens").

Bounding-box dimensions
    Mean absolute differences of the reference and the estimated length, width and height.

Velodyne RMSE
    The laser points are moved into the frame of the reference box; those inside it (optionally
    enlarged by a margin on every side) belong to the vehicle. Each point's distance to the
    surface of the fitted mesh, placed at the *estimated* pose, is exact (closest point on a
    triangle, :func:`vehrecon_jax.geometry.triangle.point_mesh_distance_sq`, the distance the 3D
    likelihood uses, in float32 on vehicle-frame coordinates; faces whose squared distances
    agree to the ranking resolution ``2**(bits - 23)`` of its nearest-face search may be taken
    for one another, so a distance can exceed the minimum by a relative 2e-5 for meshes of a
    few hundred faces, i.e. micrometres); the vehicle's error is ``sqrt(mean(d^2))``. The paper
    reports the median and the mean over vehicles.

Keypoint RMSE
    ``d_rms = sqrt(mean_k |p_k - q_k|^2)`` over corresponding keypoints in the vehicle frame, and
    over vehicles ``eps_rms^K = sqrt(mean_i d_rms_i^2)``.

Box frame of a KITTI label (level road): origin at the bottom centre ``location``; forward
``f = (cos ry, 0, -sin ry)``, up ``u = (0, -1, 0)``, left ``l = u x f = (sin ry, 0, cos ry)`` in
camera-0 coordinates; the box spans ``|x| <= l/2, |y| <= w/2, 0 <= z <= h``. This is the vehicle
frame V (x forward, y left, z up) of the rest of the package.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.eval.robust import median
from vehrecon_jax.geometry.triangle import point_mesh_distance_sq

#: Point counts are padded to the next power of two (at least this), so that the jitted
#: distance compiles once per bucket and face count rather than once per vehicle.
MIN_POINT_BUCKET = 256


def box_axes(rotation_y: float) -> np.ndarray:
    """(3, 3) rows forward, left, up of a label's box frame in camera-0 coordinates."""
    c, s = np.cos(rotation_y), np.sin(rotation_y)
    return np.array([[c, 0.0, -s], [s, 0.0, c], [0.0, -1.0, 0.0]])


def camera_to_box(points_cam0, location, rotation_y: float) -> np.ndarray:
    """Points (N, 3) in camera-0 -> the box frame V of a label."""
    offset = np.asarray(points_cam0, dtype=np.float64).reshape(-1, 3) - np.asarray(location)
    return offset @ box_axes(rotation_y).T


def box_to_camera(points_v, location, rotation_y: float) -> np.ndarray:
    """Points (N, 3) in the box frame V of a label -> camera-0 (inverse of camera_to_box)."""
    points_v = np.asarray(points_v, dtype=np.float64).reshape(-1, 3)
    return points_v @ box_axes(rotation_y) + np.asarray(location, dtype=np.float64)


def inside_box(points_v, dimensions_hwl, margin_m: float = 0.0) -> np.ndarray:
    """(N,) bool: points of the box frame inside the box of KITTI ``dimensions`` (h, w, l),
    enlarged by ``margin_m`` on every side (borders included).
    """
    h, w, length = (float(v) for v in dimensions_hwl)
    p = np.asarray(points_v, dtype=np.float64).reshape(-1, 3)
    return (
        (np.abs(p[:, 0]) <= length / 2 + margin_m)
        & (np.abs(p[:, 1]) <= w / 2 + margin_m)
        & (p[:, 2] >= -margin_m)
        & (p[:, 2] <= h + margin_m)
    )


def dimension_errors(pred_dimensions_hwl, ref_dimensions_hwl) -> dict:
    """Mean absolute errors (metres) of length, width, height over vehicles; (N, 3) inputs in
    KITTI order (h, w, l). Keys ``length_m, width_m, height_m`` (None for no vehicles).
    """
    pred = np.asarray(pred_dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    ref = np.asarray(ref_dimensions_hwl, dtype=np.float64).reshape(-1, 3)
    if pred.shape != ref.shape:
        raise ValueError(f"{len(pred)} estimated but {len(ref)} reference dimensions")
    if len(pred) == 0:
        return {"length_m": None, "width_m": None, "height_m": None}
    error = np.mean(np.abs(pred - ref), axis=0)
    return {"length_m": float(error[2]), "width_m": float(error[1]), "height_m": float(error[0])}


_squared_distances = jax.jit(point_mesh_distance_sq)


def surface_distances(points, vertices, faces) -> np.ndarray:
    """Exact distances (N,) of points to the surface of a triangle mesh (same frame)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    if n == 0:
        return np.zeros(0)
    triangles = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    if triangles.ndim != 3 or triangles.shape[1:] != (3, 3) or len(triangles) == 0:
        raise ValueError(f"faces must index triangles of vertices, got {triangles.shape}")
    bucket = max(MIN_POINT_BUCKET, 1 << (n - 1).bit_length())
    padded = np.zeros((bucket, 3), dtype=np.float32)
    padded[:n] = points
    distance_sq = _squared_distances(jnp.asarray(padded), jnp.asarray(triangles, jnp.float32))
    return np.sqrt(np.asarray(distance_sq, dtype=np.float64)[:n])


def velodyne_surface_rmse(
    points_cam0,
    ref_location,
    ref_rotation_y: float,
    ref_dimensions_hwl,
    pred_location,
    pred_rotation_y: float,
    vertices_v,
    faces,
    margin_m: float = 0.0,
) -> tuple[float | None, int]:
    """RMSE of the vehicle's laser points to the fitted mesh surface, and the number of points.

    Args:
      points_cam0: (N, 3) laser points in camera-0 (``Calibration.velodyne_to_cam0``).
      ref_*: the reference label's pose and box (selects the vehicle's points).
      pred_location, pred_rotation_y: the estimated pose the mesh is placed at.
      vertices_v, faces: the fitted mesh in its vehicle frame V.
      margin_m: enlarges the reference box on every side when selecting points.
    Returns:
      (rmse in metres or None when no point falls in the box, number of points used).
    """
    points = np.asarray(points_cam0, dtype=np.float64).reshape(-1, 3)
    in_ref = inside_box(
        camera_to_box(points, ref_location, ref_rotation_y), ref_dimensions_hwl, margin_m
    )
    selected = points[in_ref]
    if len(selected) == 0:
        return None, 0
    in_pred = camera_to_box(selected, pred_location, pred_rotation_y)
    distance = surface_distances(in_pred, vertices_v, faces)
    return float(np.sqrt(np.mean(distance**2))), int(len(selected))


def rmse_summary(per_vehicle_rmse) -> dict:
    """Median and mean of per-vehicle RMSE values (None entries left out)."""
    values = np.array([v for v in per_vehicle_rmse if v is not None], dtype=np.float64)
    return {
        "median_m": median(values),
        "mean_m": None if values.size == 0 else float(np.mean(values)),
        "n": int(values.size),
    }


def keypoint_rms(pred_keypoints, ref_keypoints, visible=None) -> np.ndarray:
    """Per-vehicle ``d_rms`` (N,) of keypoints (N, K, 3) in the vehicle frame.

    ``visible`` (N, K) bool leaves keypoints without a reference out (a vehicle with none gets
    NaN).
    """
    pred = np.asarray(pred_keypoints, dtype=np.float64)
    ref = np.asarray(ref_keypoints, dtype=np.float64)
    if pred.shape != ref.shape or pred.ndim != 3 or pred.shape[-1] != 3:
        raise ValueError(f"keypoints must be (N, K, 3) of one shape, got {pred.shape}, {ref.shape}")
    squared = np.sum((pred - ref) ** 2, axis=-1)
    mask = np.ones(squared.shape, dtype=bool) if visible is None else np.asarray(visible, bool)
    count = mask.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.where(mask, squared, 0.0).sum(axis=-1) / count)


def keypoint_rmse(per_vehicle_rms) -> float | None:
    """``eps_rms^K = sqrt(mean_i d_rms_i^2)`` over vehicles (NaN entries left out)."""
    values = np.asarray(per_vehicle_rms, dtype=np.float64).ravel()
    values = values[np.isfinite(values)]
    return None if values.size == 0 else float(np.sqrt(np.mean(values**2)))
