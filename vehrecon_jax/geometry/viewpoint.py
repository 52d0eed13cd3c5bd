"""Viewpoint of the camera on a vehicle: the one place where its sign conventions live.

The paper relates viewpoint and heading by ``vartheta = 180deg - theta - rho`` (Eq. OriViewpoint),
rho being the direction of the ray to the vehicle. We pin it down as follows (all in G, angles
counter-clockwise seen from above, i.e. positive to the left):

- ``rho = atan2(t_y, t_x)``: azimuth of the ray from the camera foot (G's origin) to the vehicle.
- viewpoint ``vartheta``: azimuth, in the vehicle frame V, of the direction from the vehicle to
  the camera: ``vartheta = pi + rho - theta`` wrapped to [0, 2 pi). So ``vartheta = 0`` sees the
  front head-on, ``pi/2`` the left side, ``pi`` the back, ``3 pi/2`` the right side.

This equals the paper's formula when its rho is measured clockwise (``rho_paper = -rho``).
The elevation is the angle under which the vehicle's origin sees the camera centre, which stands
``camera_height`` above G's origin.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def ray_azimuth(translation):
    """``rho``: azimuth in G of the ray from the camera foot to the vehicle position.

    At the camera foot itself (t = 0) the azimuth is undefined; it is taken as 0 there, with a
    zero (not NaN) gradient (double-``where``: the arguments are replaced before ``arctan2``).
    """
    x, y = translation[..., 0], translation[..., 1]
    degenerate = (x * x + y * y) < 1e-12
    safe_x = jnp.where(degenerate, 1.0, x)
    safe_y = jnp.where(degenerate, 0.0, y)
    return jnp.where(degenerate, 0.0, jnp.arctan2(safe_y, safe_x))


def viewpoint_azimuth(translation, heading):
    """``vartheta = pi + rho - theta`` in [0, 2 pi)."""
    return (jnp.pi + ray_azimuth(translation) - heading) % (2 * jnp.pi)


def viewpoint_azimuth_numpy(translation, heading) -> np.ndarray:
    """:func:`viewpoint_azimuth` in NumPy float64, for data generation on the host (no JAX
    dispatch or compilation per array shape); the same convention (tested to agree)."""
    t = np.asarray(translation, dtype=np.float64)
    rho = np.arctan2(t[..., 1], t[..., 0])
    rho = np.where(t[..., 0] ** 2 + t[..., 1] ** 2 < 1e-12, 0.0, rho)
    return np.mod(np.pi + rho - np.asarray(heading, dtype=np.float64), 2 * np.pi)


def heading_from_viewpoint(viewpoint, translation):
    """Inverse of :func:`viewpoint_azimuth`: ``theta = pi + rho - vartheta`` in [-pi, pi)."""
    theta = jnp.pi + ray_azimuth(translation) - viewpoint
    return (theta + jnp.pi) % (2 * jnp.pi) - jnp.pi


def viewpoint_elevation(translation, camera_height):
    """Elevation of the camera seen from the vehicle's origin: ``atan2(h, |t|)``."""
    distance = jnp.sqrt(jnp.sum(translation**2, axis=-1) + 1e-12)
    return jnp.arctan2(camera_height, distance)
