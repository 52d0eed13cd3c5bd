"""The probabilistic free-space grid map Phi (paper, "Scene layout", Eq. of rho_g; used by the
position prior, Eq. ``eq:Efree``).

The grid lies in the ground plane, in the ground frame G (:class:`~vehrecon_jax.geometry.ground.
GroundFrame`: origin at the foot of the camera centre, x_G forward along the viewing direction
projected on the plane, y_G to the left, z_G up). Every ground point (X_Omega) and object point
(X_Obj) is projected orthogonally onto the plane (its G coordinates x, y) and counted in its
cell. For a cell g with ``n_Omega + n_Obj > 0``

    rho_g = n_Omega^g / (n_Omega^g + n_Obj^g)          (probability that g is free space)

and cells without any point are *unknown*.

:class:`FreeSpaceGrid` is the pytree the position prior consumes.

- ``rho[i, j]`` (float32, in [0, 1]) is the value of the cell covering
  ``x_G in [origin[0] + i l, origin[0] + (i + 1) l)`` and
  ``y_G in [origin[1] + j l, origin[1] + (j + 1) l)``, with ``l = cell_size``: the first axis
  runs along x_G (forward), the second along y_G (to the left).
- ``known[i, j]`` is False for unknown cells; there ``rho`` is **0**, which is the paper's rule
  for the position prior ("unknown cells are disregarded by setting rho_g = 0"), so the prior
  can use ``rho`` directly. Use ``known`` to tell "unknown" from "fully occupied".
- ``n_ground``, ``n_object`` are the counts, kept for figures and diagnostics.

All leaves are arrays (``cell_size`` a 0-d float32), so the grid passes through ``jax.jit``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.config import SceneConfig
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.stereo.ground_plane import GROUND, OBJECT

DEFAULT_SCENE = SceneConfig()  # frozen, so a shared default is safe


class FreeSpaceGrid(NamedTuple):
    """Free-space grid map in G (see the module doc for the axes and the unknown-cell rule).

    Attributes:
      rho: (NX, NY) float32 in [0, 1], 0 where unknown.
      known: (NX, NY) bool, True where at least one point fell in the cell.
      origin: (2,) float32, G coordinates (x_G, y_G) of the corner of cell (0, 0), metres.
      cell_size: () float32, l_Phi in metres.
      n_ground, n_object: (NX, NY) int32 point counts.
    """

    rho: np.ndarray
    known: np.ndarray
    origin: np.ndarray
    cell_size: np.ndarray
    n_ground: np.ndarray
    n_object: np.ndarray

    def cell_index(self, xy_g: np.ndarray) -> np.ndarray:
        """(..., 2) G coordinates -> (..., 2) integer cell indices (may be outside the grid)."""
        return np.floor((np.asarray(xy_g) - self.origin) / self.cell_size).astype(np.int64)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres of the cells along x_G (NX,) and y_G (NY,)."""
        nx, ny = self.rho.shape
        l = float(self.cell_size)
        return (
            self.origin[0] + (np.arange(nx) + 0.5) * l,
            self.origin[1] + (np.arange(ny) + 0.5) * l,
        )


def free_space_from_counts(
    n_ground: np.ndarray, n_object: np.ndarray, origin, cell_size: float
) -> FreeSpaceGrid:
    """rho_g = n_Omega / (n_Omega + n_Obj) for known cells, 0 (and ``known`` False) elsewhere."""
    n_ground = np.asarray(n_ground, dtype=np.int32)
    n_object = np.asarray(n_object, dtype=np.int32)
    total = n_ground + n_object
    known = total > 0
    rho = np.where(known, n_ground / np.maximum(total, 1), 0.0).astype(np.float32)
    return FreeSpaceGrid(
        rho=rho,
        known=known,
        origin=np.asarray(origin, dtype=np.float32),
        cell_size=np.float32(cell_size),
        n_ground=n_ground,
        n_object=n_object,
    )


def grid_geometry(config: SceneConfig = DEFAULT_SCENE) -> tuple[np.ndarray, float, tuple[int, int]]:
    """The grid's float64 origin (corner of cell (0, 0) in G), cell size and (NX, NY) shape."""
    l = config.cell_size_m
    nx = int(np.ceil(config.grid_range_m / l))
    ny = int(np.ceil(2 * config.grid_lateral_m / l))
    return np.array([0.0, -ny * l / 2]), l, (nx, ny)


def cell_counts(points_c: np.ndarray, frame: GroundFrame, config: SceneConfig = DEFAULT_SCENE):
    """(NX, NY) int64 number of ``points_c`` (N, 3, in C) per cell of the grid of ``config``;
    points outside the grid are not counted."""
    origin, l, (nx, ny) = grid_geometry(config)
    xy = frame.to_ground(np.asarray(points_c, dtype=np.float64).reshape(-1, 3))[:, :2]
    cell = np.floor((xy - origin) / l).astype(np.int64)
    inside = (cell[:, 0] >= 0) & (cell[:, 0] < nx) & (cell[:, 1] >= 0) & (cell[:, 1] < ny)
    flat = cell[inside, 0] * ny + cell[inside, 1]
    return np.bincount(flat, minlength=nx * ny).reshape(nx, ny)


def build_free_space_grid(
    points_c: np.ndarray,
    labels: np.ndarray,
    frame: GroundFrame,
    config: SceneConfig = DEFAULT_SCENE,
) -> FreeSpaceGrid:
    """Counts ground and object points per cell of the grid ``x_G in [0, grid_range_m)``,
    ``y_G in [-grid_lateral_m, grid_lateral_m)`` with cells of ``cell_size_m``.

    Args:
      points_c: (N, 3) points in C.
      labels: (N,) GROUND / OBJECT / IGNORED (:mod:`~vehrecon_jax.stereo.ground_plane`);
        IGNORED points and points outside the grid are not counted.
      frame: the ground frame of the fitted plane.
    """
    points_c = np.asarray(points_c, dtype=np.float64)
    labels = np.asarray(labels)
    origin, l, _ = grid_geometry(config)
    n_ground, n_object = (
        cell_counts(points_c[labels == label], frame, config) for label in (GROUND, OBJECT)
    )
    return free_space_from_counts(n_ground, n_object, origin, l)


def grid_without(
    grid: FreeSpaceGrid,
    points_c: np.ndarray,
    labels: np.ndarray,
    frame: GroundFrame,
    removed: np.ndarray,
    config: SceneConfig = DEFAULT_SCENE,
) -> FreeSpaceGrid:
    """``grid`` (built by :func:`build_free_space_grid` from ``points_c`` and ``labels``) with the
    points ``removed`` (indices) taken out of its counts: the grid those points' absence would
    give, without binning the other points again."""
    points_c = np.asarray(points_c, dtype=np.float64)
    labels = np.asarray(labels)
    removed = np.unique(np.asarray(removed, dtype=np.int64))
    origin, l, _ = grid_geometry(config)
    n_ground, n_object = (
        counts - cell_counts(points_c[removed[labels[removed] == label]], frame, config)
        for counts, label in ((grid.n_ground, GROUND), (grid.n_object, OBJECT))
    )
    return free_space_from_counts(n_ground, n_object, origin, l)
