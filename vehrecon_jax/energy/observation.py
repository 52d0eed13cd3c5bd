"""Everything the energy knows about one detected vehicle: the ``Observation`` pytree.

The paper's observation vector ``o = (o_det, o_cnn)`` ("Probabilistic model for vehicle
reconstruction") with ``o_det = (X_v, ^lB, ^rB)`` and ``o_cnn`` the CNN's heatmaps and
distributions, plus the scene knowledge the priors need (ground frame, free-space grid window) and
the camera numbers needed to project the model.

Every field is an array of a fixed shape, so observations of many vehicles can be stacked and
``vmap``-ed, and an energy can be ``jit``-ted once per shape. Variable-size inputs are padded:
the vehicle points to ``max_points`` with a mask, the free-space grid cut to a fixed window.

Conventions used by the fields (frames as in ``vehrecon_jax.geometry.ground``):

- Image coordinates are those of :func:`vehrecon_jax.geometry.camera.project`: continuous, pixel
  ``(col, row)`` has its centre at ``(u, v) = (col, row)``.
- Boxes are ``(u_min, v_min, u_max, v_max)`` in those coordinates.
- A heatmap of shape ``(h, w)`` covers the image rectangle ``heatmap_boxes[i]`` uniformly:
  heatmap pixel ``(r, c)`` covers ``u in [u0 + c W/w, u0 + (c+1) W/w]`` with ``W = u1 - u0``
  (likewise rows), so its centre is at ``u0 + (c + 1/2) W / w``. A crop of image pixels
  ``[a, b)`` therefore has the box edge ``u0 = a - 1/2``, ``u1 = b - 1/2``.
- The free-space window is indexed ``[ix, iy]``: cell ``(ix, iy)`` is the square
  ``[ox + ix l, ox + (ix+1) l] x [oy + iy l, oy + (iy+1) l]`` of the ground frame G, with
  ``(ox, oy) = freespace_origin`` and ``l = freespace_cell_size``. Cells outside the window are
  treated like unknown cells (rho = 0, no penalty).
- The viewpoint distribution has ``n_bins`` equal bins over [0, 2 pi): bin ``b`` is
  ``[b, b+1) * 2 pi / n_bins`` of the azimuth of :mod:`vehrecon_jax.geometry.viewpoint`.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from flax import struct

from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame

#: Name used in error messages for observations built from in-memory arrays.
SOURCE = "observation"


@struct.dataclass
class Observation:
    """The inputs of every energy term for one vehicle (all arrays float32 unless said).

    Attributes:
      points: (P, 3) the vehicle's 3D points X_v in C, padded to P rows.
      point_mask: (P,) bool, True for real points, False for padding.
      point_sigma: (P,) depth uncertainty sigma_x of each point in metres (paper, "3D
        likelihood": error propagation with sigma_disp = 1 px). Padding rows hold 1.
      ground: the ground frame G (rotation (3, 3) with columns x_G, y_G, z_G in C; origin (3,)).
      camera_height: () height of the camera centre above the ground plane, metres (elevation
        of the viewpoint, visibility look-up).
      rig: the rectified stereo rig (fx, fy, cx, cy, baseline as () arrays; offset (3,)).
      box_left, box_right: (4,) detection boxes ^lB, ^rB (u_min, v_min, u_max, v_max), pixels.
      keypoint_heatmaps: (2, C_A, h, w) in [0, 1]; [0] left image, [1] right image; channel c is
        appearance keypoint ``model.appearance[c]``.
      wireframe_heatmaps: (2, 4, h, w) in [0, 1]; sides in ``shape.model.SIDES`` order
        (front, back, left, right).
      heatmap_boxes: (2, 4) the image rectangle each image's heatmaps cover (see module doc).
      freespace_rho: (Gx, Gy) probability rho_g that a cell is free space.
      freespace_unknown: (Gx, Gy) bool, True for cells without any projected point.
      freespace_origin: (2,) (x, y) in G of the window's minimum corner, metres.
      freespace_cell_size: () cell edge length l_Phi, metres.
      viewpoint_probs: (n_bins,) the CNN's viewpoint distribution Pi_vartheta (sums to 1).
      viewpoint_mode: () the most likely viewpoint vartheta_CNN in [0, 2 pi), radians.
      type_probs: (T,) the CNN's type distribution Pi_T, in ``model.type_names`` order.
    """

    points: jnp.ndarray
    point_mask: jnp.ndarray
    point_sigma: jnp.ndarray
    ground: GroundFrame
    camera_height: jnp.ndarray
    rig: StereoRig
    box_left: jnp.ndarray
    box_right: jnp.ndarray
    keypoint_heatmaps: jnp.ndarray
    wireframe_heatmaps: jnp.ndarray
    heatmap_boxes: jnp.ndarray
    freespace_rho: jnp.ndarray
    freespace_unknown: jnp.ndarray
    freespace_origin: jnp.ndarray
    freespace_cell_size: jnp.ndarray
    viewpoint_probs: jnp.ndarray
    viewpoint_mode: jnp.ndarray
    type_probs: jnp.ndarray

    @property
    def n_points(self) -> jnp.ndarray:
        """Number of real (unpadded) points."""
        return jnp.sum(self.point_mask, axis=-1)


def _array(name: str, value, shape: tuple | None = None, ndim: int | None = None) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if ndim is not None and array.ndim != ndim:
        raise InputError(SOURCE, f"{name}: expected {ndim} dimensions, got shape {array.shape}")
    if shape is not None and array.shape != shape:
        raise InputError(SOURCE, f"{name}: expected shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(SOURCE, f"{name}: contains non-finite values")
    return array


def _probabilities(name: str, value) -> np.ndarray:
    probs = _array(name, value, ndim=1)
    if probs.size == 0 or np.any(probs < 0) or probs.sum() <= 0:
        raise InputError(SOURCE, f"{name}: expected non-negative probabilities with a positive sum")
    return probs / probs.sum()


def _unit_interval(name: str, value, ndim: int) -> np.ndarray:
    array = _array(name, value, ndim=ndim)
    if np.any(array < 0) or np.any(array > 1):
        raise InputError(SOURCE, f"{name}: values must lie in [0, 1]")
    return array


def _box(name: str, value) -> np.ndarray:
    box = _array(name, value, shape=(4,))
    if not (box[2] > box[0] and box[3] > box[1]):
        raise InputError(SOURCE, f"{name}: expected u_min < u_max and v_min < v_max, got {box}")
    return box


def pad_points(points, sigma, max_points: int):
    """Pads (or evenly subsamples) N points to ``max_points`` rows.

    Subsampling keeps every k-th point (deterministic, spatially even for image-ordered points).
    Returns (points (P, 3), mask (P,), sigma (P,)) as NumPy arrays.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    sigma = np.asarray(sigma, dtype=np.float64).reshape(-1)
    n = points.shape[0]
    if n > max_points:
        keep = np.linspace(0, n - 1, max_points).round().astype(np.int64)
        points, sigma, n = points[keep], sigma[keep], max_points
    padded = np.zeros((max_points, 3))
    padded_sigma = np.ones(max_points)
    padded[:n], padded_sigma[:n] = points, sigma
    mask = np.arange(max_points) < n
    return padded, mask, padded_sigma


def freespace_window(rho, unknown, grid_origin, cell_size: float, centre, size: int):
    """Cuts a ``size`` x ``size`` window of a free-space grid around ``centre`` (x, y in G).

    The full grid uses the same ``[ix, iy]`` convention as :class:`Observation`; cells of the
    window that fall outside the grid are unknown. The window is aligned to the grid's cells.

    Returns:
      (rho (size, size), unknown (size, size) bool, window_origin (2,)) as NumPy arrays.
    """
    rho = np.asarray(rho, dtype=np.float64)
    unknown = np.asarray(unknown, dtype=bool)
    if rho.ndim != 2 or unknown.shape != rho.shape:
        raise InputError(SOURCE, f"free-space grid: rho {rho.shape} and unknown {unknown.shape}")
    grid_origin = np.asarray(grid_origin, dtype=np.float64).reshape(2)
    start = np.floor((np.asarray(centre, dtype=np.float64).reshape(2) - grid_origin) / cell_size)
    start = start.astype(np.int64) - size // 2
    window_rho = np.zeros((size, size))
    window_unknown = np.ones((size, size), dtype=bool)
    lo = np.maximum(start, 0)
    hi = np.minimum(start + size, rho.shape)
    if np.all(hi > lo):
        dst = (slice(lo[0] - start[0], hi[0] - start[0]), slice(lo[1] - start[1], hi[1] - start[1]))
        src = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
        window_rho[dst] = rho[src]
        window_unknown[dst] = unknown[src]
    return window_rho, window_unknown, grid_origin + start * cell_size


def make_observation(
    *,
    points,
    point_sigma,
    ground: GroundFrame,
    camera_height: float,
    rig: StereoRig,
    box_left,
    box_right,
    max_points: int = 2000,
    keypoint_heatmaps=None,
    wireframe_heatmaps=None,
    heatmap_boxes=None,
    n_keypoints: int = 36,
    heatmap_size: int = 56,
    freespace_rho=None,
    freespace_unknown=None,
    freespace_origin=(0.0, 0.0),
    freespace_cell_size: float = 0.25,
    viewpoint_probs=None,
    viewpoint_mode: float | None = None,
    type_probs=None,
    n_types: int = 7,
    n_viewpoint_bins: int = 360,
) -> Observation:
    """Validates plain (NumPy) arrays and packs them into an :class:`Observation`.

    Missing CNN outputs become uninformative ones, which make the CNN terms constant:
    heatmaps of zeros (E_K = E_W = 0), uniform viewpoint and type distributions. A missing
    free-space window becomes a 1 x 1 unknown window (E_P = 0). ``heatmap_boxes`` defaults to the
    detection boxes (the CNN sees the tight crop). ``viewpoint_mode`` defaults to the centre of
    the most probable bin.

    Raises:
      InputError: on wrong shapes, non-finite values, probabilities or heatmaps outside [0, 1],
        or empty boxes.
    """
    points = _array("points", points).reshape(-1, 3) if np.size(points) else np.zeros((0, 3))
    sigma = _array("point_sigma", point_sigma).reshape(-1)
    if sigma.shape[0] != points.shape[0]:
        raise InputError(SOURCE, f"point_sigma: {sigma.shape[0]} values for {len(points)} points")
    if np.any(sigma <= 0):
        raise InputError(SOURCE, "point_sigma: must be positive")
    padded, mask, padded_sigma = pad_points(points, sigma, max_points)

    box_left, box_right = _box("box_left", box_left), _box("box_right", box_right)
    if heatmap_boxes is None:
        heatmap_boxes = np.stack([box_left, box_right])
    heatmap_boxes = _array("heatmap_boxes", heatmap_boxes, ndim=2)
    heatmap_boxes = np.stack([_box(f"heatmap_boxes[{i}]", b) for i, b in enumerate(heatmap_boxes)])
    if keypoint_heatmaps is None:
        keypoint_heatmaps = np.zeros((2, n_keypoints, heatmap_size, heatmap_size))
    keypoint_heatmaps = _unit_interval("keypoint_heatmaps", keypoint_heatmaps, ndim=4)
    hw = keypoint_heatmaps.shape[2:]
    if wireframe_heatmaps is None:
        wireframe_heatmaps = np.zeros((2, 4, *hw))
    wireframe_heatmaps = _unit_interval("wireframe_heatmaps", wireframe_heatmaps, ndim=4)
    if keypoint_heatmaps.shape[0] != 2 or wireframe_heatmaps.shape != (2, 4, *hw):
        raise InputError(
            SOURCE,
            f"heatmaps: expected (2, C_A, h, w) and (2, 4, h, w), got {keypoint_heatmaps.shape}"
            f" and {wireframe_heatmaps.shape}",
        )
    if heatmap_boxes.shape != (2, 4):
        raise InputError(SOURCE, f"heatmap_boxes: expected shape (2, 4), got {heatmap_boxes.shape}")

    if freespace_rho is None:
        freespace_rho, freespace_unknown = np.zeros((1, 1)), np.ones((1, 1), dtype=bool)
    freespace_rho = _unit_interval("freespace_rho", freespace_rho, ndim=2)
    if freespace_unknown is None:
        freespace_unknown = np.zeros(freespace_rho.shape, dtype=bool)
    freespace_unknown = np.asarray(freespace_unknown, dtype=bool)
    if freespace_unknown.shape != freespace_rho.shape:
        raise InputError(SOURCE, "freespace_unknown: shape differs from freespace_rho")
    if not freespace_cell_size > 0:
        raise InputError(
            SOURCE, f"freespace_cell_size: must be positive, got {freespace_cell_size}"
        )

    if viewpoint_probs is None:
        viewpoint_probs = np.ones(n_viewpoint_bins)
    viewpoint_probs = _probabilities("viewpoint_probs", viewpoint_probs)
    if viewpoint_mode is None:
        bin_width = 2 * np.pi / viewpoint_probs.size
        viewpoint_mode = (np.argmax(viewpoint_probs) + 0.5) * bin_width
    viewpoint_mode = float(np.mod(viewpoint_mode, 2 * np.pi))
    type_probs = _probabilities(
        "type_probs", np.ones(n_types) if type_probs is None else type_probs
    )

    f32 = lambda x: jnp.asarray(x, dtype=jnp.float32)  # noqa: E731
    return Observation(
        points=f32(padded),
        point_mask=jnp.asarray(mask),
        point_sigma=f32(padded_sigma),
        ground=GroundFrame(f32(ground.rotation), f32(ground.origin)),
        camera_height=f32(camera_height),
        rig=StereoRig(
            f32(rig.fx),
            f32(rig.fy),
            f32(rig.cx),
            f32(rig.cy),
            f32(rig.baseline),
            f32(np.asarray(rig.offset, dtype=np.float64).reshape(3)),
        ),
        box_left=f32(box_left),
        box_right=f32(box_right),
        keypoint_heatmaps=f32(keypoint_heatmaps),
        wireframe_heatmaps=f32(wireframe_heatmaps),
        heatmap_boxes=f32(heatmap_boxes),
        freespace_rho=f32(freespace_rho),
        freespace_unknown=jnp.asarray(freespace_unknown),
        freespace_origin=f32(np.asarray(freespace_origin, dtype=np.float64).reshape(2)),
        freespace_cell_size=f32(freespace_cell_size),
        viewpoint_probs=f32(viewpoint_probs),
        viewpoint_mode=f32(viewpoint_mode),
        type_probs=f32(type_probs),
    )
