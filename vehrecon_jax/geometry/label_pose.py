"""Exact conversions between a vehicle state (t, theta on the ground plane) and KITTI label poses.

A KITTI label gives the bottom centre ``location`` in the rectified camera-0 frame, the heading
``rotation_y`` about camera-0's y axis, and the observation angle ``alpha``. The object's forward
axis in camera coordinates is ``(cos ry, 0, -sin ry)`` (devkit box convention: ``x`` along the
length, rotated by ``R_y(ry)``).

For a level road (normal ``-y_C``) ``rotation_y = -theta - pi/2``. For a tilted plane the forward
axis lies in the plane and is not horizontal in C; ``rotation_y`` then describes its projection on
C's x-z plane, and the inverse lifts that direction back into the plane along y_C, so the round
trip state -> label -> state is exact for every plane that is not vertical.

Host-side NumPy float64: these run at the I/O boundary, where exactness matters and jit does not.
"""

from __future__ import annotations

import numpy as np

from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame


def wrap_angle_np(angle):
    """Wraps to [-pi, pi) (NumPy)."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def alpha_from_rotation_y(rotation_y, location):
    """KITTI observation angle: ``alpha = rotation_y - atan2(x, z)``, wrapped to [-pi, pi).

    ``location`` (..., 3) is the label location (camera-0 frame), as in the devkit.
    """
    location = np.asarray(location, dtype=np.float64)
    return wrap_angle_np(rotation_y - np.arctan2(location[..., 0], location[..., 2]))


def rotation_y_from_alpha(alpha, location):
    location = np.asarray(location, dtype=np.float64)
    return wrap_angle_np(alpha + np.arctan2(location[..., 0], location[..., 2]))


def viewpoint_from_alpha(alpha) -> np.ndarray:
    """The viewpoint ``vartheta`` (:mod:`vehrecon_jax.geometry.viewpoint`) of a KITTI observation
    angle: ``vartheta = alpha - pi/2`` wrapped to [0, 2 pi).

    For a level road ``rotation_y = -theta - pi/2`` and ``atan2(x, z) = -rho``, so
    ``alpha = rotation_y - atan2(x, z) = rho - theta - pi/2`` and
    ``vartheta = pi + rho - theta = alpha + 3 pi / 2``. Exact for a level camera at camera 0;
    KITTI measures alpha from camera 0, 6 cm beside camera 2, and a tilted road adds its tilt
    (both well below a degree beyond a few metres).
    """
    return np.mod(np.asarray(alpha, dtype=np.float64) - np.pi / 2, 2 * np.pi)


def state_to_label_pose(frame: GroundFrame, rig: StereoRig, translation, theta):
    """(t, theta) in G -> (location in camera-0, rotation_y, alpha).

    Returns:
      location: (3,) bottom centre of the vehicle box in the rectified camera-0 frame.
      rotation_y, alpha: radians in [-pi, pi).
    """
    rot = np.asarray(frame.rotation, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    location_c = rot @ np.array([t[0], t[1], 0.0]) + np.asarray(frame.origin, dtype=np.float64)
    location = location_c - np.asarray(rig.offset, dtype=np.float64)
    forward = rot @ np.array([np.cos(theta), np.sin(theta), 0.0])
    rotation_y = wrap_angle_np(np.arctan2(-forward[2], forward[0]))
    return location, float(rotation_y), float(alpha_from_rotation_y(rotation_y, location))


def label_pose_to_state(frame: GroundFrame, rig: StereoRig, location, rotation_y):
    """(location in camera-0, rotation_y) -> (t (2,), theta in [-pi, pi)).

    The location is projected orthogonally onto the plane (a label whose box does not stand on
    the plane loses its height offset, which the state cannot represent).
    """
    rot = np.asarray(frame.rotation, dtype=np.float64)
    location_c = np.asarray(location, dtype=np.float64) + np.asarray(rig.offset, dtype=np.float64)
    t = (rot.T @ (location_c - np.asarray(frame.origin, dtype=np.float64)))[:2]
    n = rot[:, 2]
    if abs(n[1]) < 1e-9:
        raise ValueError("ground plane contains the camera's y axis: rotation_y is undefined")
    c, s = np.cos(rotation_y), np.sin(rotation_y)
    # forward = (c, a, -s) with n . forward = 0: the horizontal direction lifted into the plane
    a = -(n[0] * c - n[2] * s) / n[1]
    forward_g = rot.T @ np.array([c, a, -s])
    theta = wrap_angle_np(np.arctan2(forward_g[1], forward_g[0]))
    return t, float(theta)


def ray_angle(frame: GroundFrame, translation):
    """Direction ``rho`` of the viewing ray to a ground point, in G: ``atan2(y, x)``.

    The origin of G is the foot of the camera centre, so this is the azimuth of the ray's
    ground projection, 0 straight ahead, positive to the left.
    """
    t = np.asarray(translation, dtype=np.float64)
    return np.arctan2(t[..., 1], t[..., 0])
