"""Exact synthetic stereo geometry for tests: a ray-cast disparity map of a level road with
axis-aligned boxes standing on it, and the instance mask of every box."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.geometry.camera import StereoRig

RIG = StereoRig(fx=500.0, fy=500.0, cx=320.0, cy=110.0, baseline=0.54, offset=np.zeros(3))
SHAPE = (240, 640)
CAMERA_HEIGHT = 1.65


class Box(NamedTuple):
    """Axis-aligned box in C: x (right), y (down), z (forward) ranges."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]


def car(x_centre: float, z_centre: float, length: float = 4.2, width: float = 1.8, height=1.5):
    """A car-sized box on the road, its length along z (seen from behind/front) or x."""
    return Box(
        (x_centre - width / 2, x_centre + width / 2),
        (CAMERA_HEIGHT - height, CAMERA_HEIGHT),
        (z_centre - length / 2, z_centre + length / 2),
    )


class Scene(NamedTuple):
    disparity: np.ndarray  # (H, W) float32, NaN where the ray hits nothing (sky)
    instance: np.ndarray  # (H, W) int: -1 road / sky, k = box k


def render(boxes, rig: StereoRig = RIG, shape=SHAPE, camera_height=CAMERA_HEIGHT) -> Scene:
    """Nearest hit of every pixel ray with the road (y = camera_height) and the boxes."""
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    ray = np.stack([(u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, np.ones_like(u)], axis=-1)
    depth = np.where(ray[..., 1] > 1e-9, camera_height / np.maximum(ray[..., 1], 1e-9), np.inf)
    instance = np.full(shape, -1)
    for k, box in enumerate(boxes):
        near = np.zeros(shape)
        far = np.full(shape, np.inf)
        for axis, (low, high) in enumerate(box):
            direction = ray[..., axis]
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = low / direction, high / direction
            t_low, t_high = np.minimum(t1, t2), np.maximum(t1, t2)
            parallel = np.abs(direction) < 1e-12
            inside = (low <= 0) & (0 <= high)
            t_low = np.where(parallel, np.where(inside, -np.inf, np.inf), t_low)
            t_high = np.where(parallel, np.where(inside, np.inf, -np.inf), t_high)
            near, far = np.maximum(near, t_low), np.minimum(far, t_high)
        hit = (near <= far) & (near > 0) & (near < depth)  # t along the ray = depth (r_z = 1)
        depth = np.where(hit, near, depth)
        instance = np.where(hit, k, instance)
    disparity = np.where(np.isfinite(depth), rig.fx * rig.baseline / depth, np.nan)
    return Scene(disparity.astype(np.float32), instance)
