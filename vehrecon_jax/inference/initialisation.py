"""The initial particle s_0^1 of the sampler (paper, "Inference", "Initialisation").

- Position t_0^1: the centre of the minimum-area 2D rectangle enclosing the vehicle's 3D points
  X_v projected onto the ground plane (the G frame's x-y plane). When stereo sees only two sides
  (an L of points, a right-triangle hull) the box along the two sides and the box along the
  hypotenuse have the same area, so noise decides between centres about 0.8 m apart for a car;
  the sampler's +-1.5 m first interval covers that (tested).
- Heading theta_0^1: the most likely viewpoint of the CNN's distribution Pi_vartheta, turned into
  a heading with the ray to t_0^1 (``heading_from_viewpoint`` of
  :mod:`vehrecon_jax.geometry.viewpoint`, the one place for that convention).
- Shape gamma_0^1: the type mode gamma^tau of the most likely type of Pi_T.

Every function takes plain arrays, so the initialisation does not depend on the energies or on
any observation pytree. The minimum-area rectangle runs on the host in NumPy (float64), before
jit: it is computed once per vehicle, needs a convex hull (a data-dependent number of vertices,
awkward under jit), and costs about a millisecond for 2,000 points. The heading and shape parts
are jnp and jittable.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.geometry.viewpoint import heading_from_viewpoint
from vehrecon_jax.state import VehicleState


class Rectangle(NamedTuple):
    """An oriented rectangle in the plane.

    Attributes:
      centre: (2,) centre.
      size: (2,) side lengths along ``angle`` and perpendicular to it.
      angle: direction of the first side, radians in [0, pi/2).
    """

    centre: np.ndarray
    size: np.ndarray
    angle: float


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Vertices (H, 2) of the convex hull, counter-clockwise (Andrew's monotone chain).

    Degenerate inputs are fine: one distinct point gives one vertex, collinear points the two
    extremes.
    """
    points = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)  # sorted
    if len(points) <= 2:
        return points

    def half(ordered):
        chain: list[np.ndarray] = []
        for p in ordered:
            while len(chain) >= 2:
                a, b = chain[-2], chain[-1]
                if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 0:
                    break
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(points), half(points[::-1])
    return np.array(lower[:-1] + upper[:-1])


def minimum_area_rectangle(points: np.ndarray) -> Rectangle:
    """The minimum-area rectangle enclosing 2D ``points`` (N, 2), by rotating calipers.

    A minimum-area enclosing rectangle has one side collinear with an edge of the convex hull
    (Freeman & Shapira, 1975), so it suffices to try each hull edge's direction: rotate the hull
    so that the edge is axis-parallel and take the axis-aligned box. Exact; O(H^2) for H hull
    vertices, vectorised.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(points) == 0 or not np.all(np.isfinite(points)):
        raise ValueError("minimum_area_rectangle needs at least one point, all finite")
    hull = convex_hull(points)
    if len(hull) == 1:
        return Rectangle(hull[0].copy(), np.zeros(2), 0.0)
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    cos, sin = np.cos(angles)[:, None], np.sin(angles)[:, None]
    u = hull[None, :, 0] * cos + hull[None, :, 1] * sin  # coordinates along the edge (A, H)
    v = -hull[None, :, 0] * sin + hull[None, :, 1] * cos  # and perpendicular to it
    lo_u, hi_u, lo_v, hi_v = u.min(1), u.max(1), v.min(1), v.max(1)
    best = int(np.argmin((hi_u - lo_u) * (hi_v - lo_v)))
    cu, cv = (lo_u[best] + hi_u[best]) / 2, (lo_v[best] + hi_v[best]) / 2
    c, s = float(cos[best, 0]), float(sin[best, 0])
    centre = np.array([c * cu - s * cv, s * cu + c * cv])
    size = np.array([hi_u[best] - lo_u[best], hi_v[best] - lo_v[best]])
    return Rectangle(centre, size, float(angles[best]))


def initial_position(
    points: np.ndarray,
    mask: np.ndarray | None = None,
    ground: GroundFrame | None = None,
    source: str = "vehicle points",
) -> np.ndarray:
    """t_0^1: centre of the minimum-area rectangle of the points' ground projections.

    Args:
      points: (N, 3) vehicle points in C when ``ground`` is given, else (N, 2) or (N, 3) in G
        (projecting onto the ground plane is dropping z_G).
      mask: (N,) bool, valid points (padding excluded); None: all.
      ground: the ground frame, to move camera-frame points into G.
    Raises:
      InputError: no valid point.
    """
    points = np.asarray(points, dtype=np.float64)
    points = points.reshape(-1, points.shape[-1])
    if ground is not None:
        points = np.asarray(ground.to_ground(points), dtype=np.float64)
    points = points[:, :2]
    if mask is not None:
        points = points[np.asarray(mask, dtype=bool).reshape(-1)]
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        raise InputError(source, "no valid (finite, unmasked) point to initialise the position")
    return minimum_area_rectangle(points).centre.astype(np.float32)


def viewpoint_bin_centres(n_bins: int) -> jnp.ndarray:
    """Default viewpoint bins, those of the energy's ``Observation``: n equal bins over
    [0, 2 pi), bin k = ``[k, k + 1) 2 pi / n``, so its centre is ``(k + 1/2) 2 pi / n``."""
    return (jnp.arange(n_bins, dtype=jnp.float32) + 0.5) * (2 * jnp.pi / n_bins)


def most_likely_viewpoint(viewpoint_probs, bin_centres=None) -> jnp.ndarray:
    """The centre of the most probable viewpoint bin (first one on ties)."""
    viewpoint_probs = jnp.asarray(viewpoint_probs)
    if bin_centres is None:
        bin_centres = viewpoint_bin_centres(viewpoint_probs.shape[-1])
    return jnp.asarray(bin_centres, jnp.float32)[jnp.argmax(viewpoint_probs, axis=-1)]


def initial_heading(viewpoint_probs, translation, bin_centres=None) -> jnp.ndarray:
    """theta_0^1 = pi + rho(t_0^1) - vartheta_CNN, in [-pi, pi) (Eq. OriViewpoint)."""
    viewpoint = most_likely_viewpoint(viewpoint_probs, bin_centres)
    return heading_from_viewpoint(viewpoint, jnp.asarray(translation, jnp.float32))


def initial_shape(type_probs, type_modes) -> jnp.ndarray:
    """gamma_0^1 = gamma^tau of the most probable type (``type_modes`` (T, n_s))."""
    return jnp.asarray(type_modes, jnp.float32)[jnp.argmax(jnp.asarray(type_probs), axis=-1)]


def initial_particle(
    points: np.ndarray,
    viewpoint_probs,
    type_probs,
    type_modes,
    mask: np.ndarray | None = None,
    ground: GroundFrame | None = None,
    bin_centres=None,
    source: str = "vehicle points",
) -> VehicleState:
    """s_0^1 = (t_0^1, theta_0^1, gamma_0^1) as the paper's "Initialisation" defines it.

    ``points``/``mask``/``ground`` as :func:`initial_position`; ``viewpoint_probs`` (n_bins,),
    ``type_probs`` (T,), ``type_modes`` (T, n_s) (``ShapeModel.type_modes``).
    """
    translation = jnp.asarray(initial_position(points, mask, ground, source))
    return VehicleState(
        translation=translation,
        heading=initial_heading(viewpoint_probs, translation, bin_centres).astype(jnp.float32),
        shape=initial_shape(type_probs, type_modes),
    )
