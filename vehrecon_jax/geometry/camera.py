"""Rectified stereo rig: projection, triangulation from disparity, depth uncertainty.

Frames (``docs/conventions.md``): the camera frame C is the rectified *left* camera (KITTI's
camera 2), x right, y down, z forward, origin at its projection centre. KITTI labels and LiDAR
calibrations live in the rectified camera-0 frame instead; the two differ by the translation
``offset`` read from the 4th column of P2 (``X_C = X_cam0 + offset``), which is non-zero in
object calibrations (about 6 cm in x) and zero in the stereo-2015 ones.

Every function is pure and jittable. With only NumPy (or Python) inputs it computes in NumPy,
so host code (point clouds of a whole image) neither compiles per array shape nor leaves float64;
as soon as one input is a JAX array or tracer it computes in ``jnp``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

#: Disparity uncertainty used for error propagation (paper, "3D likelihood": 1 px).
SIGMA_DISPARITY_PX = 1.0


class StereoRig(NamedTuple):
    """A rectified stereo pair, as a pytree of scalars and one 3-vector.

    Attributes:
      fx, fy: focal lengths in pixels.
      cx, cy: principal point in pixels.
      baseline: distance between the projection centres in metres (right camera at +baseline x).
      offset: (3,) translation from the rectified camera-0 frame to C (KITTI object calibs).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    offset: np.ndarray

    @classmethod
    def from_projections(cls, p_left: np.ndarray, p_right: np.ndarray) -> StereoRig:
        """Builds the rig from KITTI's 3x4 P2 (left) and P3 (right).

        ``P = K [I | t]``: the camera's translation is ``t = K^-1 P[:, 3]`` and the baseline is
        ``(P2[0,3] - P3[0,3]) / fx``, exact for rectified pairs that share K.
        """
        p_left = np.asarray(p_left, dtype=np.float64).reshape(3, 4)
        p_right = np.asarray(p_right, dtype=np.float64).reshape(3, 4)
        k = p_left[:, :3]
        fx, fy = k[0, 0], k[1, 1]
        if fx <= 0 or fy <= 0:
            raise ValueError(f"focal length must be positive, got fx={fx}, fy={fy}")
        if not np.allclose(k, p_right[:, :3], rtol=1e-6, atol=1e-6):
            raise ValueError("P2 and P3 must share their intrinsic matrix (rectified pair)")
        offset = np.linalg.solve(k, p_left[:, 3])
        baseline = (p_left[0, 3] - p_right[0, 3]) / fx
        if baseline <= 0:
            raise ValueError(
                f"baseline must be positive (right camera to the right), got {baseline}"
            )
        return cls(float(fx), float(fy), float(k[0, 2]), float(k[1, 2]), float(baseline), offset)

    @property
    def intrinsics(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def _namespace(*arrays):
    """``jnp`` if any input is a JAX array (or tracer), else ``np``."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def _rig_leaves(rig: StereoRig):
    return (rig.fx, rig.fy, rig.cx, rig.cy, rig.baseline)


def project(rig: StereoRig, points: jnp.ndarray) -> jnp.ndarray:
    """Pinhole projection into the left image: ``u = fx X/Z + cx``, ``v = fy Y/Z + cy``.

    Args:
      points: (..., 3) in C. Points with Z <= 0 project to finite (meaningless) coordinates;
        callers test ``Z > 0`` themselves.
    Returns:
      (..., 2) pixel coordinates (u, v).
    """
    xp = _namespace(points, *_rig_leaves(rig))
    z = points[..., 2]
    safe_z = xp.where(xp.abs(z) > 1e-6, z, 1e-6)
    u = rig.fx * points[..., 0] / safe_z + rig.cx
    v = rig.fy * points[..., 1] / safe_z + rig.cy
    return xp.stack([u, v], axis=-1)


def project_right(rig: StereoRig, points: jnp.ndarray) -> jnp.ndarray:
    """Projection into the right image: the left projection shifted by the disparity fB/Z."""
    xp = _namespace(points, *_rig_leaves(rig))
    uv = project(rig, points)
    z = points[..., 2]
    safe_z = xp.where(xp.abs(z) > 1e-6, z, 1e-6)
    shift = xp.stack([-rig.fx * rig.baseline / safe_z, xp.zeros_like(safe_z)], axis=-1)
    return uv + shift


def disparity_of_depth(rig: StereoRig, depth: jnp.ndarray) -> jnp.ndarray:
    """``d = fx B / Z``."""
    return rig.fx * rig.baseline / depth


def triangulate(rig: StereoRig, u, v, disparity) -> jnp.ndarray:
    """Inverse of :func:`project` given the disparity: ``Z = fx B / d``, ``X = (u - cx) Z / fx``.

    Args:
      u, v, disparity: arrays of one shape (disparity > 0).
    Returns:
      (..., 3) points in C.
    """
    xp = _namespace(u, v, disparity, *_rig_leaves(rig))
    z = rig.fx * rig.baseline / disparity
    x = (u - rig.cx) * z / rig.fx
    y = (v - rig.cy) * z / rig.fy
    return xp.stack([x, y, z], axis=-1)


def depth_sigma(rig: StereoRig, depth, sigma_disparity: float = SIGMA_DISPARITY_PX):
    """Depth uncertainty by first-order error propagation of ``Z = fB/d``:

    ``sigma_Z = |dZ/dd| sigma_d = Z^2 sigma_d / (f B)``  (paper, "3D likelihood").
    """
    return depth**2 * sigma_disparity / (rig.fx * rig.baseline)


def cam0_to_camera(rig: StereoRig, points_cam0):
    """Rectified camera-0 frame (KITTI labels, LiDAR calib) -> C."""
    return points_cam0 + rig.offset


def camera_to_cam0(rig: StereoRig, points):
    """C -> rectified camera-0 frame."""
    return points - rig.offset
