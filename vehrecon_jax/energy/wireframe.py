"""Wireframe likelihood (paper, "Wireframe likelihood"; docs/conventions.md for the closed form).

``E_W = (1/2) sum_{i in {l, r}} sum_{w in sides} log(1 - BC(I_i^w, H_i^w))``

``I_i^w`` is the blurred image of the visible projected wireframe edges of side ``w``, sampled at
the centres of the heatmap's pixels. Blurring a thin line with a Gaussian of standard deviation
``s`` is, up to a constant factor that the normalisation of BC removes, ``exp(-d^2 / 2 s^2)``
with ``d`` the distance to the line; for several edges we take the nearest edge,
``I(p) = exp(-min_e d(p, e)^2 / 2 s_e^2)``, which is jittable and differentiable.
``s_e = f sigma_M / Z_e`` is the projection of the ASM's generalisation error
``sigma_M = cfg.sigma_model_m`` (10 cm) at the depth ``Z_e`` of the edge's midpoint: more blur
for vehicles close to the camera.

``BC(I, H) = sum_p sqrt(I_p H_p) / sqrt(sum_p I_p sum_p H_p)`` is the Bhattacharyya coefficient
of the two maps normalised to sum 1; by Cauchy-Schwarz it lies in [0, 1] and is 1 exactly when
the maps are proportional. It is computed from ``sqrt(I) = exp(-d^2 / 4 s^2)`` and ``sqrt(H)``
(a constant), so no square root of the state-dependent map is differentiated. A side without
visible edges, or a heatmap of zeros, gives BC = 0 and contributes ``log 1 = 0``. BC is clipped
to ``1 - 1e-6``.

Edges are visible when the look-up table says so and both ends are in front of the camera.
Only visible edges can be nearest, so the scan runs over (edge, side) pairs of visible edges
only (an edge of two sides is two pairs), gathered to the front of a list as long as the most
pairs the look-up table shows from any viewpoint (:func:`side_pairs`: 82 of the template
model's 134 pairs of 104 edges); each pair updates its own side's minimum. The minima are those
over every edge of every side, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.energy.heatmap import heatmap_pixel_centres
from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.visibility import MIN_DEPTH_M, visible_edges
from vehrecon_jax.geometry.camera import project, project_right
from vehrecon_jax.geometry.ground import vehicle_to_camera
from vehrecon_jax.geometry.select_minmax import clip_finite
from vehrecon_jax.geometry.triangle import index_bits, pack_distance_and_index
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState

#: BC is clipped to [0, 1 - BC_EPSILON] before log(1 - BC).
BC_EPSILON = 1e-6


def bhattacharyya_coefficient(sqrt_a: jnp.ndarray, sqrt_b: jnp.ndarray) -> jnp.ndarray:
    """BC of two non-negative maps given their square roots; 0 when either map is all zeros."""
    # The select keeps XLA from turning this product-sum into a dot: under the sampler's vmap
    # over vehicles that dot ran 3x slower than the whole blurred-image computation (measured).
    numerator = jnp.sum(jnp.where(sqrt_b > 0, sqrt_a * sqrt_b, 0.0))
    norm_sq = jnp.sum(sqrt_a**2) * jnp.sum(sqrt_b**2)
    safe = jnp.where(norm_sq > 0, norm_sq, 1.0)
    return jnp.where(norm_sq > 0, numerator / jnp.sqrt(safe), 0.0)


def segment_distance_sq_2d(px, py, start, end):
    """Squared distances of 2D points (coordinate arrays ``px``, ``py``) to one segment."""
    direction = end - start
    length_sq = jnp.sum(direction**2)
    inv_length_sq = jnp.where(length_sq > 0, 1.0 / jnp.where(length_sq > 0, length_sq, 1.0), 0.0)
    dx, dy = px - start[0], py - start[1]
    t = clip_finite((dx * direction[0] + dy * direction[1]) * inv_length_sq, 0.0, 1.0)
    rx, ry = dx - t * direction[0], dy - t * direction[1]
    return rx * rx + ry * ry


def _scan_pairs(pixels, pair_uv, pair_blur, pair_side, pair_valid, carry_index: bool):
    """Per side, the running minimum over its (edge, side) pairs of ``d(p, e)^2 / 2 s_e^2``
    (4, N).

    A ``lax.scan`` over the pairs: memory O(4 N) instead of the O(4 N B) of a broadcast, which
    XLA materialises (gigabytes for 200 particles). Each step updates only its side's row (a
    dynamic slice: one compare and select per pixel instead of four, measured 16 % faster than
    a select over all four rows for the template model's pairs). With ``carry_index`` the carry
    holds the minimum packed with the pair's index
    (:func:`~vehrecon_jax.geometry.triangle.pack_distance_and_index`) and the indices (-1 for
    no pair) are returned instead; otherwise the minima (``inf`` for no pair).

    Args:
      pixels: (N, 2) pixel centres.
      pair_uv: (B, 2, 2) projected ends of each pair's edge.
      pair_blur: (B,) blur ``s_e`` in pixels.
      pair_side: (B,) int32 side index in 0..3.
      pair_valid: (B,) bool, the pair's edge visible (invalid pairs change nothing).
    """
    px, py = pixels[:, 0], pixels[:, 1]
    bits = index_bits(pair_uv.shape[0])
    int_type = jnp.int64 if pixels.dtype == jnp.float64 else jnp.int32
    empty = jnp.iinfo(int_type).max if carry_index else jnp.inf

    def visit(nearest, pair):
        index, uv, blur, side, valid = pair
        value = segment_distance_sq_2d(px, py, uv[0], uv[1]) / (2.0 * blur**2)
        row = jax.lax.dynamic_index_in_dim(nearest, side, keepdims=False)
        if carry_index:
            packed = pack_distance_and_index(value, index, bits)
            row = jnp.where(valid, jnp.minimum(row, packed), row)
        else:  # a compare and a select (select_minmax), the pair's validity folded in
            row = jnp.where(valid & (value < row), value, row)
        return jax.lax.dynamic_update_index_in_dim(nearest, row, side, 0), None

    pairs = (
        jnp.arange(pair_uv.shape[0], dtype=jnp.int32),
        pair_uv,
        pair_blur,
        pair_side.astype(jnp.int32),
        pair_valid,
    )
    init = jnp.full((4, pixels.shape[0]), empty, int_type if carry_index else pixels.dtype)
    nearest, _ = jax.lax.scan(visit, init, pairs)
    if not carry_index:
        return nearest
    return jnp.where(nearest == empty, -1, nearest & ((1 << bits) - 1)).astype(jnp.int32)


def _nearest_pair_measure_reevaluated(pixels, pair_uv, pair_blur, pair_side, pair_valid):
    """The same minima, as the measure of the nearest pair re-evaluated differentiably."""
    index = _scan_pairs(
        *jax.lax.stop_gradient((pixels, pair_uv, pair_blur)), pair_side, pair_valid, True
    )
    uv, blur = pair_uv[jnp.maximum(index, 0)], pair_blur[jnp.maximum(index, 0)]  # (4, N, ...)
    direction = uv[..., 1, :] - uv[..., 0, :]
    length_sq = jnp.sum(direction**2, axis=-1)
    safe_length_sq = jnp.where(length_sq > 0, length_sq, 1.0)
    offset = pixels[None] - uv[..., 0, :]
    t = jnp.clip(jnp.sum(offset * direction, axis=-1) / safe_length_sq, 0.0, 1.0)
    t = jnp.where(length_sq > 0, t, 0.0)
    measure = jnp.sum((offset - t[..., None] * direction) ** 2, axis=-1) / (2.0 * blur**2)
    return jnp.where(index >= 0, measure, jnp.inf)


@jax.custom_jvp
def nearest_pair_measure(pixels, pair_uv, pair_blur, pair_side, pair_valid):
    """``min_{valid pairs (e, w)} d(p, e)^2 / 2 s_e^2`` per side w (4, N); ``inf`` for sides
    without a valid pair (arguments: :func:`_scan_pairs`).

    The value comes from the plain running-minimum scan; derivatives from re-evaluating the
    nearest pair of each side and pixel (the derivative of the minimum where it is unique),
    which needs a gather that would otherwise slow the forward pass down about 4x.
    """
    return _scan_pairs(pixels, pair_uv, pair_blur, pair_side, pair_valid, False)


@nearest_pair_measure.defjvp
def _nearest_pair_measure_jvp(primals, tangents):
    return jax.jvp(_nearest_pair_measure_reevaluated, primals, tangents)


def all_pairs(edge_uv, blur_px, edge_in_side):
    """Every (edge, side) combination as pairs (4 E of them), valid where ``edge_in_side``."""
    n_edges = edge_uv.shape[0]
    edge = np.repeat(np.arange(n_edges), 4)
    side = np.tile(np.arange(4, dtype=np.int32), n_edges)
    return edge_uv[edge], blur_px[edge], jnp.asarray(side), edge_in_side.reshape(-1)


def nearest_edge_measure(pixels, edge_uv, blur_px, edge_in_side):
    """``min_{e in side w} d(p, e)^2 / 2 s_e^2`` (4, N); ``inf`` for sides without edges.

    Args:
      edge_uv: (E, 2, 2) projected edge ends.
      blur_px: (E,) blur ``s_e`` in pixels.
      edge_in_side: (E, 4) bool, edge visible and member of side w.
    """
    return nearest_pair_measure(pixels, *all_pairs(edge_uv, blur_px, edge_in_side))


def _sqrt_from_measure(measure):
    finite = jnp.isfinite(measure)
    return jnp.where(finite, jnp.exp(-0.5 * jnp.where(finite, measure, 0.0)), 0.0)


def blurred_wireframe_sqrt(pixels, edge_uv, blur_px, edge_in_side):
    """``sqrt(I^w) = exp(-min_e d^2 / 4 s_e^2)`` (4, N) at pixel centres (N, 2), four sides.

    Args: as :func:`nearest_edge_measure`.
    """
    return _sqrt_from_measure(nearest_edge_measure(pixels, edge_uv, blur_px, edge_in_side))


class SidePairs(NamedTuple):
    """The (edge, side) memberships of a model's wireframe, static (NumPy) where it can be.

    Attributes:
      edge: (B,) edge index of each pair.
      side: (B,) its side.
      budget: the most pairs the look-up table shows from any viewpoint (Python int): the
        scan's length.
    """

    edge: np.ndarray
    side: np.ndarray
    budget: int


def side_pairs(model: ShapeModel) -> SidePairs | None:
    """The model's (edge, side) pairs and their budget (:class:`SidePairs`), read from the
    (concrete) ``edge_sides`` and look-up table at trace time: 134 pairs of the template
    model's 104 edges, at most 82 visible at once. ``None`` when the model is traced (passed
    through a jit boundary instead of closed over): then every combination is scanned."""
    try:
        sides = np.asarray(model.edge_sides)
        table = np.asarray(model.visibility_edges)
    except jax.errors.TracerArrayConversionError:
        return None
    edge, side = np.nonzero(sides)
    flat = table.reshape(-1, sides.shape[0])
    budget = max(int(flat[:, edge].sum(axis=-1).max(initial=0)), 1)
    return SidePairs(edge.astype(np.int32), side.astype(np.int32), budget)


def visible_first(valid, budget: int):
    """Indices (budget,) of the ``valid`` (B,) entries, in their order, padded with others.

    Every entry outside the first ``budget`` is invalid when the budget is the table's maximum,
    so the minima over the gathered pairs equal those over all pairs.
    """
    return jnp.argsort(~valid, stable=True)[:budget]


def _sqrt_wireframe_images(state: VehicleState, obs: Observation, model: ShapeModel, cfg):
    """``sqrt(I_i^w)`` (2, 4, h*w) at the heatmap pixel centres of both images."""
    keypoints_v = synthesize(model, state.shape)
    keypoints_c = vehicle_to_camera(obs.ground, state.translation, state.heading, keypoints_v)
    ends_c = keypoints_c[model.edges]  # (E, 2, 3)
    in_front = jnp.all(ends_c[..., 2] > MIN_DEPTH_M, axis=-1)
    visible = visible_edges(state, obs, model) & in_front
    pairs = side_pairs(model)
    if pairs is None:
        n_edges = ends_c.shape[0]
        edge = jnp.repeat(jnp.arange(n_edges), 4)
        side = jnp.tile(jnp.arange(4, dtype=jnp.int32), n_edges)
        valid = (visible[:, None] & model.edge_sides).reshape(-1)
    else:
        order = visible_first(visible[pairs.edge], pairs.budget)
        edge, side = jnp.asarray(pairs.edge)[order], jnp.asarray(pairs.side)[order]
        valid = visible[edge]
    ends_c = ends_c[edge]  # (B, 2, 3), one row per pair
    mid_depth = jnp.maximum(jnp.mean(ends_c[..., 2], axis=-1), MIN_DEPTH_M)
    blur_px = obs.rig.fx * cfg.sigma_model_m / mid_depth
    pair_uv = jnp.stack([project(obs.rig, ends_c), project_right(obs.rig, ends_c)])  # (2,B,2,2)
    heatmap_shape = obs.wireframe_heatmaps.shape[-2:]

    def image(box, uv):
        pixels = heatmap_pixel_centres(box, heatmap_shape).reshape(-1, 2)
        return _sqrt_from_measure(nearest_pair_measure(pixels, uv, blur_px, side, valid))

    return jax.vmap(image)(obs.heatmap_boxes, pair_uv)


def wireframe_images(state: VehicleState, obs: Observation, model: ShapeModel, cfg):
    """The blurred wireframe images ``I_i^w`` (2, 4, h, w) on the heatmaps' pixel grids."""
    sqrt_images = _sqrt_wireframe_images(state, obs, model, cfg)
    return (sqrt_images**2).reshape(obs.wireframe_heatmaps.shape)


def wireframe_bhattacharyya(state: VehicleState, obs: Observation, model: ShapeModel, cfg):
    """``E_W`` for one state (a scalar <= 0)."""
    sqrt_images = _sqrt_wireframe_images(state, obs, model, cfg)  # (2, 4, h*w)
    sqrt_heatmaps = jnp.sqrt(obs.wireframe_heatmaps).reshape(sqrt_images.shape)
    bc = jax.vmap(jax.vmap(bhattacharyya_coefficient))(sqrt_images, sqrt_heatmaps)  # (2, 4)
    return 0.5 * jnp.sum(jnp.log1p(-jnp.clip(bc, 0.0, 1.0 - BC_EPSILON)))
