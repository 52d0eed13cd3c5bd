"""Pose errors and the paper's pose criteria (paper, "Test setup" / "Evaluation criteria",
Tabs. "PoseResults", "EvalLongLat", "ResultsDistance").

Position error on the ground plane
    ``d_t = |P (t_pred - t_ref)|`` with ``P = I - n n^T`` the projection onto the road plane of
    unit normal ``n``. The state of a vehicle lives on the ground plane, and a KITTI label gives
    the bottom centre of its box; we take the plane's normal as the camera's ``-y`` axis
    (``DEFAULT_UP``), i.e. the error of the label locations in the camera's x-z plane. We chose
    it over a plane fitted through the reference box bottoms because it needs no fit (a frame
    may hold a single car) and it is the same for every method; KITTI's camera is mounted level
    with the road to within a few degrees, where the two differ by at most a factor of
    ``cos(tilt)`` (0.4 % at 5 degrees, tested), and the height difference of the two boxes,
    which the state cannot represent, is dropped in both. Pass another ``up`` for a known plane.

Heading error
    ``d_theta = |wrap(theta_pred - theta_ref)|`` in [0, 180] degrees, wrapped at +-180 degrees
    (a prediction of 179 degrees for a reference of -179 degrees is 2 degrees off). KITTI's
    ``rotation_y`` is the heading up to sign and a constant (``rotation_y = -theta - pi/2`` on a
    level road), so differences of ``rotation_y`` are heading differences.

Lateral / longitudinal split
    Relative to the viewing ray from the left camera centre to the reference position, both
    projected onto the plane: ``lon = d . r`` along the ray (positive: the prediction is too
    far), ``lat = d . (r x up)`` across it (positive: to the right in the image).

Distance bins
    The distance of a vehicle is the ground-plane distance of its reference position from the
    camera centre. Bins are [5, 10), [10, 15), [15, 20) and [20, inf) m; each reports the median
    errors, the stereo depth sigma ``sigma_x = Z^2 sigma_d / (f B)`` at its edges
    (:func:`vehrecon_jax.geometry.camera.depth_sigma`, sigma_d = 1 px as in the paper) and the
    perpendicular error ``eps_p = distance * tan(eps_theta_Med)`` at its edges (paper, Fig.
    "Perpendicular").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.eval.robust import median, median_absolute_deviation, percent_below
from vehrecon_jax.geometry.camera import SIGMA_DISPARITY_PX, StereoRig, depth_sigma
from vehrecon_jax.geometry.label_pose import wrap_angle_np

#: Road-plane normal (pointing up) used for label locations: the camera's -y axis.
DEFAULT_UP = (0.0, -1.0, 0.0)

#: Thresholds of the pose table: t25/t50/t75 in metres, theta5/10/22.5 in degrees.
POSITION_THRESHOLDS_M = {"t25": 0.25, "t50": 0.50, "t75": 0.75}
HEADING_THRESHOLDS_DEG = {"theta5": 5.0, "theta10": 10.0, "theta22_5": 22.5}

#: Distance bins of Tab. "ResultsDistance" (lower edge inclusive, upper exclusive).
DISTANCE_BINS_M = ((5.0, 10.0), (10.0, 15.0), (15.0, 20.0), (20.0, np.inf))


class PositionErrors(NamedTuple):
    """Per-vehicle position errors (metres), (N,) each.

    Attributes:
      euclidean: ``d_t``, the ground-plane distance of prediction and reference.
      longitudinal: signed component along the viewing ray.
      lateral: signed component across it.
      distance: ground-plane distance of the reference from the camera centre.
    """

    euclidean: np.ndarray
    longitudinal: np.ndarray
    lateral: np.ndarray
    distance: np.ndarray


def position_errors(
    pred_location,
    ref_location,
    up=DEFAULT_UP,
    camera_centre=(0.0, 0.0, 0.0),
) -> PositionErrors:
    """Ground-plane position errors of predicted vs reference positions, (N, 3) each.

    Args:
      pred_location, ref_location: points in one camera frame (KITTI label locations are in the
        rectified camera-0 frame).
      up: the plane normal in that frame (need not be unit length).
      camera_centre: the centre of the viewing rays in that frame; for label locations and a
        KITTI rig, ``-rig.offset`` (the left camera's centre in camera-0 coordinates).
    """
    pred = np.asarray(pred_location, dtype=np.float64).reshape(-1, 3)
    ref = np.asarray(ref_location, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(up, dtype=np.float64)
    n = n / np.linalg.norm(n)
    project = np.eye(3) - np.outer(n, n)
    difference = (pred - ref) @ project  # projection is symmetric
    ray = (ref - np.asarray(camera_centre, dtype=np.float64)) @ project
    distance = np.linalg.norm(ray, axis=-1)
    ray_unit = ray / np.where(distance > 0, distance, 1.0)[:, None]
    across = np.cross(ray_unit, n)
    return PositionErrors(
        euclidean=np.linalg.norm(difference, axis=-1),
        longitudinal=np.sum(difference * ray_unit, axis=-1),
        lateral=np.sum(difference * across, axis=-1),
        distance=distance,
    )


def heading_errors_deg(pred_heading, ref_heading) -> np.ndarray:
    """``|wrap(pred - ref)|`` in degrees, in [0, 180]; inputs in radians."""
    difference = wrap_angle_np(np.asarray(pred_heading) - np.asarray(ref_heading))
    return np.degrees(np.abs(difference))


def pose_summary(position_error_m, heading_error_deg) -> dict:
    """The columns of the paper's pose table (percentages, metres, degrees).

    Keys: ``t25, t50, t75, theta5, theta10, theta22_5, t75_theta5`` (percent of vehicles whose
    error is strictly smaller than the threshold), ``median_t_m, mad_t_m, median_theta_deg,
    mad_theta_deg`` and ``n``. Every value is None for an empty sample.
    """
    d_t = np.asarray(position_error_m, dtype=np.float64).ravel()
    d_theta = np.asarray(heading_error_deg, dtype=np.float64).ravel()
    if d_t.shape != d_theta.shape:
        raise ValueError(f"{d_t.size} position errors but {d_theta.size} heading errors")
    summary: dict = {"n": int(d_t.size)}
    for key, threshold in POSITION_THRESHOLDS_M.items():
        summary[key] = percent_below(d_t, threshold)
    for key, threshold in HEADING_THRESHOLDS_DEG.items():
        summary[key] = percent_below(d_theta, threshold)
    both = (d_t < POSITION_THRESHOLDS_M["t75"]) & (d_theta < HEADING_THRESHOLDS_DEG["theta5"])
    summary["t75_theta5"] = None if d_t.size == 0 else float(100.0 * np.mean(both))
    summary["median_t_m"] = median(d_t)
    summary["mad_t_m"] = median_absolute_deviation(d_t)
    summary["median_theta_deg"] = median(d_theta)
    summary["mad_theta_deg"] = median_absolute_deviation(d_theta)
    return summary


def lateral_longitudinal_summary(lateral_m, longitudinal_m) -> dict:
    """Tab. "EvalLongLat": percent of vehicles whose lateral / longitudinal coordinate is within
    25, 50 and 75 cm (``|error| < threshold``), keys ``t25_lat ... t75_lon``, plus the medians of
    the absolute components.
    """
    lat = np.abs(np.asarray(lateral_m, dtype=np.float64).ravel())
    lon = np.abs(np.asarray(longitudinal_m, dtype=np.float64).ravel())
    summary: dict = {}
    for name, values in (("lat", lat), ("lon", lon)):
        for key, threshold in POSITION_THRESHOLDS_M.items():
            summary[f"{key}_{name}"] = percent_below(values, threshold)
    summary["median_lat_m"] = median(lat)
    summary["median_lon_m"] = median(lon)
    return summary


def _bin_name(lo: float, hi: float) -> str:
    return f">{lo:g}" if np.isinf(hi) else f"{lo:g}-{hi:g}"


def distance_bin_summary(
    distance_m,
    position_error_m,
    heading_error_deg,
    rig: StereoRig | None,
    sigma_disparity_px: float = SIGMA_DISPARITY_PX,
    bins=DISTANCE_BINS_M,
) -> list[dict]:
    """Tab. "ResultsDistance": per distance bin the count, the median position and heading
    errors, the depth sigma range ``sigma_x_m = [sigma(lo), sigma(hi)]`` (upper None for the open
    bin; both None without a rig) and the perpendicular range ``perpendicular_m``.
    """
    distance = np.asarray(distance_m, dtype=np.float64).ravel()
    d_t = np.asarray(position_error_m, dtype=np.float64).ravel()
    d_theta = np.asarray(heading_error_deg, dtype=np.float64).ravel()
    rows = []
    for lo, hi in bins:
        inside = (distance >= lo) & (distance < hi)
        med_theta = median(d_theta[inside])
        finite_hi = None if np.isinf(hi) else float(hi)
        if rig is None:
            sigma = [None, None]
        else:
            sigma = [
                float(depth_sigma(rig, lo, sigma_disparity_px)),
                None if finite_hi is None else float(depth_sigma(rig, hi, sigma_disparity_px)),
            ]
        if med_theta is None or med_theta >= 90.0:
            # the perpendicular of a ray turned by 90 degrees or more is unbounded: undefined
            perpendicular = [None, None]
        else:
            tan = float(np.tan(np.radians(med_theta)))
            perpendicular = [lo * tan, None if finite_hi is None else finite_hi * tan]
        rows.append(
            {
                "bin": _bin_name(lo, hi),
                "lo_m": float(lo),
                "hi_m": finite_hi,
                "n": int(np.count_nonzero(inside)),
                "sigma_x_m": sigma,
                "median_theta_deg": med_theta,
                "perpendicular_m": perpendicular,
                "median_t_m": median(d_t[inside]),
            }
        )
    return rows
