"""A simulated 64-beam LiDAR sweep (Velodyne HDL-64E as mounted on the KITTI car).

Beams: 64 elevations evenly spaced from +2.0 to -24.9 degrees, azimuth steps of 0.09 degrees
(the HDL-64E at 10 Hz). Mounting: KITTI's, 8 cm above and 27 cm behind camera 0, axes x forward,
y left, z up; ``X_cam0 = R_vc X_velo + t_vc`` (``Tr_velo_to_cam``; ``R0_rect`` is the identity for
rendered frames).

Ray casting. The scene is rasterised once into a virtual pinhole camera at the LiDAR's origin
(camera-0 axes), wide enough for the simulated sector. The faces seen at the 3x3 pixels around a
beam's direction are its candidates; the beam returns at the nearest candidate triangle it
pierces (exact ray-triangle intersection), so every return lies on the mesh surface. A beam whose
true first hit is a face seen at none of these pixels (sub-pixel slivers) returns from the next
surface or not at all. Ranges get Gaussian noise (2 cm, the
HDL-64E's specification) and the reflectance is the surface's mean albedo.

Only the forward sector of +-``sector_deg`` (default 50 degrees, beyond the camera's +-41) is
simulated: the rendered street is not modelled behind or far beside the car.
"""

from __future__ import annotations

import numpy as np

from vehrecon_jax.render.rasterizer import Intrinsics, rasterize
from vehrecon_jax.render.scene import PackedScene

#: Rotation velodyne -> camera-0 axes (x_c = -y_v, y_c = -z_v, z_c = x_v).
R_VELO_TO_CAM = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
#: Translation of Tr_velo_to_cam: the LiDAR 0.27 m behind and 0.08 m above camera 0.
T_VELO_TO_CAM = np.array([0.0, -0.08, -0.27])
ELEVATIONS_DEG = np.linspace(2.0, -24.9, 64)
AZIMUTH_STEP_DEG = 0.09
RANGE_NOISE_M = 0.02
MAX_RANGE_M = 120.0


def velo_to_cam_matrix() -> np.ndarray:
    """(3, 4) Tr_velo_to_cam."""
    return np.concatenate([R_VELO_TO_CAM, T_VELO_TO_CAM[:, None]], axis=1)


def _pierce(vertices, faces, candidates, rays) -> np.ndarray:
    """Distance along unit ``rays`` (from the origin) to triangle ``candidates`` (-1: none), +inf
    where the ray misses the triangle (Moeller-Trumbore)."""
    tri = vertices[faces[np.maximum(candidates, 0)]]  # (B, 3, 3)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pvec = np.cross(rays, e2)
    det = np.einsum("bj,bj->b", e1, pvec)
    safe = np.where(np.abs(det) > 1e-12, det, 1.0)
    tvec = -tri[:, 0]
    bu = np.einsum("bj,bj->b", tvec, pvec) / safe
    qvec = np.cross(tvec, e1)
    bv = np.einsum("bj,bj->b", rays, qvec) / safe
    dist = np.einsum("bj,bj->b", e2, qvec) / safe
    tol = 1e-6
    hit = (candidates >= 0) & (np.abs(det) > 1e-12) & (bu >= -tol) & (bv >= -tol)
    hit &= (bu + bv <= 1 + tol) & (dist > 0.5) & (dist < MAX_RANGE_M)
    return np.where(hit, dist, np.inf)


def simulate_sweep(
    scene: PackedScene,
    world_to_cam0: tuple[np.ndarray, np.ndarray],
    rng: np.random.Generator,
    sector_deg: float = 50.0,
    image_width: int = 900,
) -> np.ndarray:
    """(N, 4) float32 points (x, y, z in the LiDAR frame, reflectance).

    Args:
      scene: the packed scene (vertices in the world frame W).
      world_to_cam0: (R, t) with ``X_cam0 = R X_W + t``.
    """
    rot, trans = (np.asarray(a, dtype=np.float64) for a in world_to_cam0)
    # virtual camera: camera-0 axes at the LiDAR origin, X_L = X_cam0 - (LiDAR origin in cam0)
    origin_cam0 = T_VELO_TO_CAM  # R_vc @ 0 + t_vc
    sector = np.deg2rad(sector_deg)
    fx = image_width / 2 / np.tan(sector)
    el = np.deg2rad(ELEVATIONS_DEG)
    max_down = np.tan(-el.min()) / np.cos(sector) * 1.02
    max_up = np.tan(el.max()) * 1.1 + 0.01
    cy = max_up * fx
    height = int(np.ceil((max_up + max_down) * fx))
    intrinsics = Intrinsics(fx, fx, image_width / 2, cy, image_width, height)
    vertices = scene.vertices @ rot.T + (trans - origin_cam0)
    fragments = rasterize(vertices, scene.faces, intrinsics)

    az = np.deg2rad(np.arange(-sector_deg, sector_deg, AZIMUTH_STEP_DEG))
    el_grid, az_grid = np.meshgrid(el, az, indexing="ij")
    # direction in LiDAR axes (x fwd, y left, z up) -> virtual-camera axes
    d_velo = np.stack(
        [np.cos(el_grid) * np.cos(az_grid), np.cos(el_grid) * np.sin(az_grid), np.sin(el_grid)], -1
    ).reshape(-1, 3)
    d_cam = d_velo @ R_VELO_TO_CAM.T
    u = np.round(fx * d_cam[:, 0] / d_cam[:, 2] + intrinsics.cx).astype(np.int64)
    v = np.round(fx * d_cam[:, 1] / d_cam[:, 2] + cy).astype(np.int64)
    # candidate faces: the one seen at the beam's pixel, then (for beams that miss it) those at the
    # 8 neighbouring pixels; the beam returns at the nearest candidate triangle it pierces
    # (Moeller-Trumbore), so every return lies on the mesh surface
    inside = (u >= 0) & (u < image_width) & (v >= 0) & (v < height)
    u, v, d_cam, d_velo = u[inside], v[inside], d_cam[inside], d_velo[inside]
    distance = np.full(len(u), np.inf)
    face = np.full(len(u), -1, dtype=np.int64)
    for du, dv in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)):
        todo = np.flatnonzero(~np.isfinite(distance)) if (du, dv) != (0, 0) else np.arange(len(u))
        if todo.size == 0:
            break
        cand = fragments.face[
            np.clip(v[todo] + dv, 0, height - 1), np.clip(u[todo] + du, 0, image_width - 1)
        ]
        hit = _pierce(vertices, scene.faces, cand, d_cam[todo])
        better = hit < distance[todo]
        distance[todo[better]] = hit[better]
        face[todo[better]] = cand[better]
    ok = np.isfinite(distance)
    d_velo = d_velo[ok]
    distance = distance[ok] + rng.normal(0.0, RANGE_NOISE_M, size=int(ok.sum()))
    points = d_velo * distance[:, None]
    reflectance = scene.colour[scene.face_material[face[ok]]].mean(axis=1)
    return np.concatenate([points, reflectance[:, None]], axis=1).astype(np.float32)
