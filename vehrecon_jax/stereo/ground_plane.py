"""The ground plane Omega by RANSAC, and the split into ground points X_Omega and object points
X_Obj (paper, "Scene layout"; the RANSAC method of Coenen et al. 2018).

Method:

1. Candidates: points below the camera (``Y > 0`` in C) nearer than ``ransac_max_depth_m``,
   where the height of a point is accurate (sigma_Z grows with Z^2).
2. RANSAC: ``ransac_iterations`` minimal samples of three points give planes ``n.X + d = 0``
   with ``n`` oriented up. A plane is admissible only if it agrees with the prior for a camera on
   a vehicle: tilt ``angle(n, -y_C) <= max_plane_tilt_deg`` and camera height
   ``|d - prior_camera_height_m| <= camera_height_tolerance_m``. The admissible plane with the
   most points within ``ransac_inlier_m`` wins (all samples scored at once, vectorised).
   It must hold at least ``ransac_min_inlier_fraction`` of the candidates: a plane through three
   nearly collinear points of a wall or a car can satisfy the prior by chance.
3. Refinement: total least squares (the smallest right singular vector of the centred inliers),
   repeated three times with the inliers re-selected, which removes RANSAC's sample noise.
4. Classification of *all* points by their height ``h = n.X + d`` above the plane: a point is a
   ground point if ``|h| <= max(ransac_inlier_m, k sigma_h)``, where
   ``sigma_h = |n . X / Z| sigma_Z`` propagates the depth sigma along the viewing ray (a far
   road point is noisier in height, and a fixed threshold would call the distant road an
   object). Points higher than that are object points, except those above
   ``object_max_height_m`` (tree canopies, overhangs: they do not occupy the road for a vehicle)
   and those below the plane (mismatches), which are neither.

The paper counts every non-inlier as an object point; the two exclusions of step 4 are ours and
only affect the free-space map, where a canopy over a parked car's cell or a mismatched point
under the road would otherwise mark free road as occupied.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.config import SceneConfig
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.ground import GroundPlane

DEFAULT_SCENE = SceneConfig()  # frozen, so a shared default is safe

#: Point classes of :attr:`GroundPlaneFit.labels`.
GROUND, OBJECT, IGNORED = 0, 1, 2

_MAX_CANDIDATES = 20000  # RANSAC scores on a random subset this large (enough for a plane)


class GroundPlaneFit(NamedTuple):
    """Result of :func:`fit_ground_plane`.

    Attributes:
      plane: the refined plane (unit normal up, offset = camera height).
      labels: (N,) int8 per point: ``GROUND`` (X_Omega), ``OBJECT`` (X_Obj) or ``IGNORED``.
      height: (N,) float32 signed height of every point above the plane, metres.
      n_inliers: inliers of the final refinement (candidates within ``ransac_inlier_m``).
      rms_m: RMS distance of those inliers to the plane.
    """

    plane: GroundPlane
    labels: np.ndarray
    height: np.ndarray
    n_inliers: int
    rms_m: float

    @property
    def is_ground(self) -> np.ndarray:
        return self.labels == GROUND

    @property
    def is_object(self) -> np.ndarray:
        return self.labels == OBJECT


def _planes_from_triples(triples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, 3, 3) point triples -> unit normals oriented up (K, 3), offsets (K,), ok (K,)."""
    normal = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norm = np.linalg.norm(normal, axis=1)
    ok = norm > 1e-9
    normal = normal / np.where(ok, norm, 1.0)[:, None]
    normal = np.where((normal[:, 1] > 0)[:, None], -normal, normal)  # up = towards -y_C
    offset = -np.einsum("kj,kj->k", normal, triples[:, 0])
    return normal, offset, ok


def _refine(
    points: np.ndarray, normal: np.ndarray, offset: float, inlier_m: float, rounds: int = 3
):
    for _ in range(rounds):
        inliers = np.abs(points @ normal + offset) <= inlier_m
        if inliers.sum() < 3:
            break
        selected = points[inliers]
        centroid = selected.mean(axis=0)
        _, _, vt = np.linalg.svd(selected - centroid, full_matrices=False)
        new_normal = vt[-1] if vt[-1][1] <= 0 else -vt[-1]
        normal, offset = new_normal, float(-new_normal @ centroid)
    inliers = np.abs(points @ normal + offset) <= inlier_m
    residual = points[inliers] @ normal + offset
    rms = float(np.sqrt(np.mean(residual**2))) if inliers.any() else float("nan")
    return normal, offset, int(inliers.sum()), rms


def fit_plane_ransac(
    points: np.ndarray,
    config: SceneConfig = DEFAULT_SCENE,
    source: str = "point cloud",
) -> tuple[GroundPlane, int, float]:
    """RANSAC + least-squares plane through ``points`` (M, 3) in C under the ground prior.

    Works on any point set in C (stereo points, LiDAR points moved into C).

    Returns:
      (plane, n_inliers, rms_m).
    Raises:
      InputError: fewer than 3 points, no sampled plane satisfies the prior, or the best one
        holds too few inliers.
    """
    points = np.asarray(points, dtype=np.float64)
    points = points[np.all(np.isfinite(points), axis=1)]
    if points.shape[0] < 3:
        raise InputError(
            source, f"{points.shape[0]} usable points, a ground plane needs at least 3"
        )
    rng = np.random.default_rng(config.seed)
    if points.shape[0] > _MAX_CANDIDATES:
        points = points[rng.choice(points.shape[0], _MAX_CANDIDATES, replace=False)]
    samples = np.stack(
        [rng.choice(points.shape[0], 3, replace=False) for _ in range(config.ransac_iterations)]
    )
    normal, offset, ok = _planes_from_triples(points[samples])
    tilt = np.degrees(np.arccos(np.clip(-normal[:, 1], -1.0, 1.0)))
    ok &= tilt <= config.max_plane_tilt_deg
    ok &= np.abs(offset - config.prior_camera_height_m) <= config.camera_height_tolerance_m
    if not ok.any():
        raise InputError(
            source,
            f"no plane within {config.max_plane_tilt_deg:g} deg of level and "
            f"{config.camera_height_tolerance_m:g} m of the "
            f"{config.prior_camera_height_m:g} m camera height was found (is the road visible?)",
        )
    normal, offset = normal[ok], offset[ok]
    counts = np.zeros(normal.shape[0], dtype=np.int64)
    for start in range(0, normal.shape[0], 64):  # chunks bound the (K, M) distance matrix
        dist = np.abs(normal[start : start + 64] @ points.T + offset[start : start + 64, None])
        counts[start : start + 64] = (dist <= config.ransac_inlier_m).sum(axis=1)
    best = int(np.argmax(counts))
    n, d, n_inliers, rms = _refine(
        points, normal[best], float(offset[best]), config.ransac_inlier_m
    )
    tilt = float(np.degrees(np.arccos(np.clip(-n[1], -1.0, 1.0))))
    if tilt > config.max_plane_tilt_deg or abs(d - config.prior_camera_height_m) > (
        config.camera_height_tolerance_m
    ):
        raise InputError(
            source, f"the refined plane left the prior (tilt {tilt:.1f} deg, height {d:.2f} m)"
        )
    if n_inliers < config.ransac_min_inlier_fraction * points.shape[0]:
        raise InputError(
            source,
            f"the best plane within the prior holds only {n_inliers} of {points.shape[0]} points "
            f"(< {100 * config.ransac_min_inlier_fraction:g} %): no road surface found",
        )
    return GroundPlane(n, d), n_inliers, rms


def height_sigma(plane: GroundPlane, points: np.ndarray, depth_sigma: np.ndarray) -> np.ndarray:
    """Sigma of a point's height above the plane from its depth sigma.

    A stereo point moves along its viewing ray ``X = Z r`` with ``r = X / Z``, so
    ``dh/dZ = n . r`` and ``sigma_h = |n . X / Z| sigma_Z``.
    """
    z = np.where(np.abs(points[:, 2]) > 1e-6, points[:, 2], 1e-6)
    return np.abs(points @ np.asarray(plane.normal) / z) * depth_sigma


def classify_points(
    plane: GroundPlane,
    points: np.ndarray,
    depth_sigma: np.ndarray,
    config: SceneConfig = DEFAULT_SCENE,
) -> tuple[np.ndarray, np.ndarray]:
    """Labels (GROUND / OBJECT / IGNORED) and heights of points (step 4 of the module doc)."""
    points = np.asarray(points, dtype=np.float64)
    height = plane.signed_distance(points)
    tolerance = np.maximum(
        config.ransac_inlier_m,
        config.ground_sigma_factor * height_sigma(plane, points, depth_sigma),
    )
    labels = np.full(points.shape[0], IGNORED, dtype=np.int8)
    labels[np.abs(height) <= tolerance] = GROUND
    labels[(height > tolerance) & (height <= config.object_max_height_m)] = OBJECT
    return labels, height.astype(np.float32)


def fit_ground_plane(cloud, config: SceneConfig = DEFAULT_SCENE) -> GroundPlaneFit:
    """Ground plane of a :class:`~vehrecon_jax.stereo.pointcloud.PointCloud` and the split of its
    points into X_Omega and X_Obj.

    Raises:
      InputError: too few points below the camera, or no admissible plane.
    """
    points = np.asarray(cloud.points, dtype=np.float64)
    candidate = (points[:, 1] > 0) & (points[:, 2] <= config.ransac_max_depth_m)
    plane, n_inliers, rms = fit_plane_ransac(points[candidate], config, source="point cloud")
    labels, height = classify_points(plane, points, np.asarray(cloud.sigma), config)
    return GroundPlaneFit(plane, labels, height, n_inliers, rms)


def plane_difference(a: GroundPlane, b: GroundPlane) -> tuple[float, float]:
    """(angle between the normals in degrees, difference of the camera heights in metres)."""
    cos = float(np.clip(np.dot(a.normal, b.normal), -1.0, 1.0))
    return float(np.degrees(np.arccos(cos))), abs(float(a.offset) - float(b.offset))
