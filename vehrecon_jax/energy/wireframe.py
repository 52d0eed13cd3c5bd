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
Only visible edges can be nearest, so the scan runs over the visible ones only, gathered to the
front of a list as long as the most edges the look-up table shows from any viewpoint
(:func:`edge_budget`: 65 of the template model's 104; the same minima, bit for bit).
"""

from __future__ import annotations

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


def _scan_edges(pixels, edge_uv, blur_px, edge_in_side, carry_index: bool):
    """Per side, the running minimum over its edges of ``d(p, e)^2 / 2 s_e^2`` (4, N).

    A ``lax.scan`` over the edges: memory O(4 N) instead of the O(4 N E) of a broadcast, which
    XLA materialises (gigabytes for 200 particles). With ``carry_index`` the carry holds the
    minimum packed with the edge's index
    (:func:`~vehrecon_jax.geometry.triangle.pack_distance_and_index`) and the indices (-1 for
    no edge) are returned instead; otherwise the minima (``inf`` for no edge).
    """
    px, py = pixels[:, 0], pixels[:, 1]
    bits = index_bits(edge_uv.shape[0])
    int_type = jnp.int64 if pixels.dtype == jnp.float64 else jnp.int32
    empty = jnp.iinfo(int_type).max if carry_index else jnp.inf

    def visit(nearest, edge):
        index, uv, blur, in_side = edge
        value = segment_distance_sq_2d(px, py, uv[0], uv[1]) / (2.0 * blur**2)
        if carry_index:
            value = pack_distance_and_index(value, index, bits)
            return jnp.where(in_side[:, None], jnp.minimum(nearest, value[None, :]), nearest), None
        # a compare and a select per side (select_minmax), the edge's membership folded in
        closer = in_side[:, None] & (value[None, :] < nearest)
        return jnp.where(closer, value[None, :], nearest), None

    edges = (jnp.arange(edge_uv.shape[0], dtype=jnp.int32), edge_uv, blur_px, edge_in_side)
    init = jnp.full((4, pixels.shape[0]), empty, int_type if carry_index else pixels.dtype)
    nearest, _ = jax.lax.scan(visit, init, edges)
    if not carry_index:
        return nearest
    return jnp.where(nearest == empty, -1, nearest & ((1 << bits) - 1)).astype(jnp.int32)


def _nearest_edge_measure_reevaluated(pixels, edge_uv, blur_px, edge_in_side):
    """The same minima, as the measure of the nearest edge re-evaluated differentiably."""
    index = _scan_edges(*jax.lax.stop_gradient((pixels, edge_uv, blur_px)), edge_in_side, True)
    uv, blur = edge_uv[jnp.maximum(index, 0)], blur_px[jnp.maximum(index, 0)]  # (4, N, ...)
    direction = uv[..., 1, :] - uv[..., 0, :]
    length_sq = jnp.sum(direction**2, axis=-1)
    safe_length_sq = jnp.where(length_sq > 0, length_sq, 1.0)
    offset = pixels[None] - uv[..., 0, :]
    t = jnp.clip(jnp.sum(offset * direction, axis=-1) / safe_length_sq, 0.0, 1.0)
    t = jnp.where(length_sq > 0, t, 0.0)
    measure = jnp.sum((offset - t[..., None] * direction) ** 2, axis=-1) / (2.0 * blur**2)
    return jnp.where(index >= 0, measure, jnp.inf)


@jax.custom_jvp
def nearest_edge_measure(pixels, edge_uv, blur_px, edge_in_side):
    """``min_{e in side w} d(p, e)^2 / 2 s_e^2`` (4, N); ``inf`` for sides without edges.

    The value comes from the plain running-minimum scan; derivatives from re-evaluating the
    nearest edge of each side and pixel (the derivative of the minimum where it is unique),
    which needs a gather that would otherwise slow the forward pass down about 4x.
    """
    return _scan_edges(pixels, edge_uv, blur_px, edge_in_side, False)


@nearest_edge_measure.defjvp
def _nearest_edge_measure_jvp(primals, tangents):
    return jax.jvp(_nearest_edge_measure_reevaluated, primals, tangents)


def blurred_wireframe_sqrt(pixels, edge_uv, blur_px, edge_in_side):
    """``sqrt(I^w) = exp(-min_e d^2 / 4 s_e^2)`` (4, N) at pixel centres (N, 2), four sides.

    Args:
      edge_uv: (E, 2, 2) projected edge ends.
      blur_px: (E,) blur ``s_e`` in pixels.
      edge_in_side: (E, 4) bool, edge visible and member of side w.
    """
    measure = nearest_edge_measure(pixels, edge_uv, blur_px, edge_in_side)
    finite = jnp.isfinite(measure)
    return jnp.where(finite, jnp.exp(-0.5 * jnp.where(finite, measure, 0.0)), 0.0)


def edge_budget(model: ShapeModel) -> int:
    """The most wireframe edges visible from any viewpoint of the model's look-up table.

    A Python int read from the (concrete) table at trace time, so it can size the scan; when
    the model is traced (passed through a jit boundary instead of closed over), all edges.
    """
    try:
        table = np.asarray(model.visibility_edges)
    except jax.errors.TracerArrayConversionError:
        return int(model.edges.shape[0])
    return max(int(table.sum(axis=-1).max(initial=0)), 1)


def visible_first(edge_in_side, budget: int):
    """Indices (budget,) of the edges in some side, in their order, padded with other edges.

    Every edge outside the first ``budget`` is in no side (the budget is the table's maximum),
    so the minima over the gathered edges equal those over all edges.
    """
    return jnp.argsort(~jnp.any(edge_in_side, axis=1), stable=True)[:budget]


def _sqrt_wireframe_images(state: VehicleState, obs: Observation, model: ShapeModel, cfg):
    """``sqrt(I_i^w)`` (2, 4, h*w) at the heatmap pixel centres of both images."""
    keypoints_v = synthesize(model, state.shape)
    keypoints_c = vehicle_to_camera(obs.ground, state.translation, state.heading, keypoints_v)
    ends_c = keypoints_c[model.edges]  # (E, 2, 3)
    in_front = jnp.all(ends_c[..., 2] > MIN_DEPTH_M, axis=-1)
    visible = visible_edges(state, obs, model) & in_front
    edge_in_side = visible[:, None] & model.edge_sides  # (E, 4)
    budget = edge_budget(model)
    if budget < edge_in_side.shape[0]:
        order = visible_first(edge_in_side, budget)
        ends_c, edge_in_side = ends_c[order], edge_in_side[order]
    mid_depth = jnp.maximum(jnp.mean(ends_c[..., 2], axis=-1), MIN_DEPTH_M)
    blur_px = obs.rig.fx * cfg.sigma_model_m / mid_depth
    edge_uv = jnp.stack([project(obs.rig, ends_c), project_right(obs.rig, ends_c)])  # (2,B,2,2)
    heatmap_shape = obs.wireframe_heatmaps.shape[-2:]

    def image(box, uv):
        pixels = heatmap_pixel_centres(box, heatmap_shape).reshape(-1, 2)
        return blurred_wireframe_sqrt(pixels, uv, blur_px, edge_in_side)

    return jax.vmap(image)(obs.heatmap_boxes, edge_uv)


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
