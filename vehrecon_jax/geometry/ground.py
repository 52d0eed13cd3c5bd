"""The ground plane, the ground frame G and the vehicle frame V.

Conventions (``docs/conventions.md``):

- Plane in C: ``n . X + d = 0`` with ``|n| = 1`` and ``n`` pointing up, away from the road
  (roughly ``-y_C``). The camera is above the road, so ``d > 0`` is the camera height.
- G: origin at the foot of the camera centre on the plane, ``z_G = n``, ``x_G`` = the camera's
  viewing direction ``z_C`` projected onto the plane, ``y_G = z_G x x_G`` (pointing left).
- V: origin at the bottom centre of the vehicle's box, x forward, y left, z up. A vehicle state
  places V on the plane at ``t = (x, y)`` in G with heading ``theta`` about ``z_G`` (0 = facing
  along ``x_G``, i.e. driving away from the camera; pi/2 = facing left).

``X_G = R_z(theta) X_V + (t_x, t_y, 0)`` and ``X_C = R_GC X_G + o``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np


class GroundPlane(NamedTuple):
    """``normal . X + offset = 0`` in C; unit ``normal`` pointing up; ``offset`` = camera height."""

    normal: np.ndarray
    offset: float

    @classmethod
    def from_coefficients(cls, a: float, b: float, c: float, d: float) -> GroundPlane:
        """Normalises ``aX + bY + cZ + d = 0`` and orients the normal up (towards -y_C)."""
        n = np.array([a, b, c], dtype=np.float64)
        norm = np.linalg.norm(n)
        if not np.isfinite(norm) or norm < 1e-12:
            raise ValueError(f"plane normal must be non-zero and finite, got {(a, b, c)}")
        n, d = n / norm, float(d) / norm
        if n[1] > 0:  # y_C points down: an upward normal has a negative y component
            n, d = -n, -d
        return cls(n, d)

    def signed_distance(self, points):
        """Height of points above the plane (positive above the road)."""
        return points @ self.normal + self.offset


class GroundFrame(NamedTuple):
    """The rigid transform between G and C.

    Attributes:
      rotation: (3, 3) whose columns are x_G, y_G, z_G expressed in C.
      origin: (3,) the origin of G in C (the foot of the camera centre on the plane).
    """

    rotation: np.ndarray
    origin: np.ndarray

    @classmethod
    def from_plane(cls, plane: GroundPlane) -> GroundFrame:
        n = np.asarray(plane.normal, dtype=np.float64)
        origin = -plane.offset * n
        view = np.array([0.0, 0.0, 1.0])
        x_axis = view - (view @ n) * n
        norm = np.linalg.norm(x_axis)
        if norm < 1e-6:
            raise ValueError("ground plane is perpendicular to the viewing direction")
        x_axis /= norm
        y_axis = np.cross(n, x_axis)
        return cls(np.stack([x_axis, y_axis, n], axis=1), origin)

    @classmethod
    def level(cls, camera_height: float) -> GroundFrame:
        """The frame of a level road ``camera_height`` below the camera (KITTI: about 1.65 m)."""
        return cls.from_plane(GroundPlane(np.array([0.0, -1.0, 0.0]), float(camera_height)))

    def to_camera(self, points_g):
        """(..., 3) in G -> C."""
        return points_g @ self.rotation.T + self.origin

    def to_ground(self, points_c):
        """(..., 3) in C -> G."""
        return (points_c - self.origin) @ self.rotation


def rotation_z(theta) -> jnp.ndarray:
    """Rotation by ``theta`` about z, (..., 3, 3)."""
    c, s = jnp.cos(theta), jnp.sin(theta)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack(
        [
            jnp.stack([c, -s, zero], -1),
            jnp.stack([s, c, zero], -1),
            jnp.stack([zero, zero, one], -1),
        ],
        -2,
    )


def vehicle_to_ground(translation, theta, points_v):
    """V -> G: ``R_z(theta) X_V + (t_x, t_y, 0)``. ``translation`` is (2,), points (..., 3)."""
    c, s = jnp.cos(theta), jnp.sin(theta)
    x = c * points_v[..., 0] - s * points_v[..., 1] + translation[0]
    y = s * points_v[..., 0] + c * points_v[..., 1] + translation[1]
    return jnp.stack([x, y, points_v[..., 2]], axis=-1)


def ground_to_vehicle(translation, theta, points_g):
    """G -> V, the inverse of :func:`vehicle_to_ground`."""
    c, s = jnp.cos(theta), jnp.sin(theta)
    dx = points_g[..., 0] - translation[0]
    dy = points_g[..., 1] - translation[1]
    return jnp.stack([c * dx + s * dy, -s * dx + c * dy, points_g[..., 2]], axis=-1)


def vehicle_to_camera(frame: GroundFrame, translation, theta, points_v):
    """V -> C for a vehicle at ``translation`` (G) with heading ``theta``."""
    return frame.to_camera(vehicle_to_ground(translation, theta, points_v))


def camera_to_vehicle(frame: GroundFrame, translation, theta, points_c):
    """C -> V. The 3D likelihood moves the points into V rather than the mesh into C."""
    return ground_to_vehicle(translation, theta, frame.to_ground(points_c))


def wrap_angle(angle):
    """Wraps to [-pi, pi)."""
    return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi
