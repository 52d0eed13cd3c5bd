"""Wireframe likelihood: Bhattacharyya coefficient and the blurred wireframe."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.energy.scenes import all_finite, jitted, jitted_value_and_grad, make_scene, perturb
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy.heatmap import pad_heatmaps
from vehrecon_jax.energy.wireframe import (
    BC_EPSILON,
    bhattacharyya_coefficient,
    blurred_wireframe_sqrt,
    wireframe_bhattacharyya,
    wireframe_images,
)
from vehrecon_jax.testing.models import box_model

CFG = EnergyConfig()
MODEL = box_model()
energy = jitted(wireframe_bhattacharyya)
images = jitted(wireframe_images)


def bc(a, b):
    return float(bhattacharyya_coefficient(jnp.sqrt(a), jnp.sqrt(b)))


@settings(max_examples=30)
@given(st.integers(0, 2**31 - 1), st.floats(0.01, 100.0))
def test_bc_in_unit_interval_and_one_for_identical_or_proportional_maps(seed, scale):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 1, 50) * (rng.uniform(0, 1, 50) < 0.7)
    b = rng.uniform(0, 1, 50)
    value = bc(a, b)
    assert -1e-6 <= value <= 1 + 1e-6
    if a.sum() > 0:
        assert bc(a, a) == pytest.approx(1.0, abs=1e-6)
        assert bc(a, scale * a) == pytest.approx(1.0, abs=1e-6)


def test_bc_zero_for_disjoint_or_empty_maps():
    a, b = np.array([1.0, 0, 0, 0]), np.array([0, 0, 1.0, 0])
    assert bc(a, b) == 0.0
    assert bc(a, np.zeros(4)) == 0.0


def test_heatmaps_equal_to_the_true_wireframe_give_the_lowest_energy():
    obs, state = make_scene(MODEL, seed=3, heatmap_size=24)
    own = jnp.clip(images(state, obs, MODEL, CFG), 0.0, 1.0)
    obs = dataclasses.replace(obs, wireframe_heatmaps=own)
    n_sides_seen = int(jnp.sum(jnp.sum(own, axis=(-1, -2)) > 0))
    at_truth = float(energy(state, obs, MODEL, CFG))
    assert n_sides_seen >= 2
    assert at_truth == pytest.approx(0.5 * n_sides_seen * np.log(BC_EPSILON), rel=1e-3)
    for seed in range(5):
        assert float(energy(perturb(state, seed), obs, MODEL, CFG)) > at_truth + 1.0


def test_blurred_edge_profile_is_the_closed_form_gaussian():
    pixels = jnp.stack([jnp.full(9, 5.0), jnp.arange(9.0) - 4.0], axis=-1)  # across the edge
    edge = jnp.array([[[0.0, 0.0], [10.0, 0.0]]])
    blur = jnp.array([1.5])
    sqrt_i = blurred_wireframe_sqrt(pixels, edge, blur, jnp.array([[True, False, False, False]]))
    d = np.arange(9.0) - 4.0
    assert np.allclose(sqrt_i[0] ** 2, np.exp(-(d**2) / (2 * 1.5**2)), atol=1e-6)
    assert np.all(sqrt_i[1:] == 0.0)  # sides without edges are empty


def test_energy_is_between_its_bounds():
    obs, state = make_scene(MODEL, seed=5)
    for seed in range(5):
        value = float(energy(perturb(state, seed, 2.0), obs, MODEL, CFG))
        assert 4 * np.log(BC_EPSILON) - 1e-3 <= value <= 0.0
    _, grad = jitted_value_and_grad(wireframe_bhattacharyya)(state, obs, MODEL, CFG)
    assert all_finite(grad)


def _padded(obs, margin):
    keypoint, wire, boxes = pad_heatmaps(
        obs.keypoint_heatmaps, obs.wireframe_heatmaps, obs.heatmap_boxes, margin
    )
    return dataclasses.replace(
        obs,
        keypoint_heatmaps=jnp.asarray(keypoint, jnp.float32),
        wireframe_heatmaps=jnp.asarray(wire, jnp.float32),
        heatmap_boxes=jnp.asarray(boxes, jnp.float32),
    )


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 3.0), st.integers(1, 6))
def test_a_zero_margin_never_lowers_the_wireframe_energy(seed, offset, margin):
    """The margin adds model mass outside the box to the BC's normaliser and nothing to its
    numerator (the heatmap is 0 there), so BC can only fall and E_W only rise."""
    obs, state = make_scene(MODEL, seed=seed % 50, heatmap_size=16)
    state = perturb(state, seed, offset)
    plain = float(energy(state, obs, MODEL, CFG))
    padded = float(energy(state, _padded(obs, margin), MODEL, CFG))
    assert padded >= plain - 1e-5
    assert padded <= 0.0


def test_a_zero_margin_shifts_the_preference_from_too_large_to_too_small():
    """Without a margin, model edges that leave the box cost nothing, which favours a model
    drawn too large (too close); the margin charges them."""
    obs, state = make_scene(MODEL, seed=3, heatmap_size=24)
    own = jnp.clip(images(state, obs, MODEL, CFG), 0.0, 1.0)
    obs = dataclasses.replace(obs, wireframe_heatmaps=own)
    closer = state._replace(translation=state.translation * 0.85)  # drawn larger
    farther = state._replace(translation=state.translation / 0.85)  # drawn smaller

    def closer_minus_farther(o):
        return float(energy(closer, o, MODEL, CFG)) - float(energy(farther, o, MODEL, CFG))

    assert closer_minus_farther(_padded(obs, 8)) > closer_minus_farther(obs) + 0.05


def _plain_nearest_edge_measure(pixels, edge_uv, blur_px, edge_in_side):
    """NumPy float64, written out: min over the side's edges of d(p, segment)^2 / (2 s_e^2)."""
    a, b = edge_uv[:, 0], edge_uv[:, 1]  # (E, 2)
    ab = b - a
    t = np.einsum("ned,ed->ne", pixels[:, None] - a[None], ab) / np.sum(ab**2, axis=1)
    t = np.clip(t, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]  # (N, E, 2)
    measure = np.sum((pixels[:, None] - closest) ** 2, axis=-1) / (2 * blur_px**2)  # (N, E)
    out = np.full((4, len(pixels)), np.inf)
    for side in range(4):
        members = edge_in_side[:, side]
        if members.any():
            out[side] = measure[:, members].min(axis=1)
    return out


def test_gradient_of_the_nearest_edge_measure_against_central_differences_of_the_plain_formula():
    """The custom-JVP path (the nearest edge re-evaluated) against central differences of an
    independent NumPy formula, not of the scan it replaces."""
    import jax

    from vehrecon_jax.energy.wireframe import nearest_edge_measure

    rng = np.random.default_rng(3)
    pixels = rng.uniform(0, 40, (25, 2))
    edge_uv = rng.uniform(0, 40, (6, 2, 2))
    blur = rng.uniform(1.0, 3.0, 6)
    in_side = np.zeros((6, 4), bool)
    in_side[np.arange(6), np.arange(6) % 4] = True
    in_side[5, 0] = True
    with jax.enable_x64(True):
        value = np.asarray(nearest_edge_measure(pixels, edge_uv, blur, in_side))
        np.testing.assert_allclose(
            value, _plain_nearest_edge_measure(pixels, edge_uv, blur, in_side)
        )

        def total(uv):
            m = nearest_edge_measure(jnp.asarray(pixels), uv, jnp.asarray(blur), in_side)
            return jnp.sum(jnp.where(jnp.isfinite(m), m, 0.0))

        grad = np.asarray(jax.grad(total)(jnp.asarray(edge_uv)))
    direction = rng.normal(size=edge_uv.shape)
    h = 1e-6

    def plain_total(uv):
        m = _plain_nearest_edge_measure(pixels, uv, blur, in_side)
        return np.sum(np.where(np.isfinite(m), m, 0.0))

    numeric = (plain_total(edge_uv + h * direction) - plain_total(edge_uv - h * direction)) / (
        2 * h
    )
    assert np.sum(grad * direction) == pytest.approx(numeric, rel=1e-5)


@pytest.mark.parametrize(("heading", "seen", "hidden"), [(np.pi / 2, 2, 3), (-np.pi / 2, 3, 2)])
def test_a_self_occluded_side_draws_nothing(heading, seen, hidden):
    """Self-occlusion worked out by hand: wireframe side 2 holds the box's left-side edges
    (y_V = +0.9), side 3 its right-side edges. A car 12 m straight ahead with heading +pi/2 shows
    its left side to the camera (y_V -> -x_G) and hides the right one; -pi/2 the other way round.
    The hidden side's blurred wireframe image is empty and a heatmap on it leaves E_W at 0; the
    same heatmap on the seen side lowers E_W."""
    obs, state = make_scene(MODEL, seed=2, translation=(12.0, 0.0), heading=heading)
    state = state._replace(shape=jnp.zeros_like(state.shape))
    drawn = np.asarray(images(state, obs, MODEL, CFG))  # (2, 4, S, S)
    assert drawn[:, hidden].max() == 0.0 and drawn[:, seen].max() > 0.5
    for side, expect_zero in ((hidden, True), (seen, False)):
        maps = jnp.zeros((2, 4) + drawn.shape[-2:]).at[:, side].set(1.0)
        value = float(energy(state, dataclasses.replace(obs, wireframe_heatmaps=maps), MODEL, CFG))
        assert (value == 0.0) if expect_zero else (value < -0.05)


def _template_scene(seed):
    from vehrecon_jax.shape import load_shape_model

    model = load_shape_model()
    obs, state = make_scene(model, seed=seed, heatmap_size=16)
    return model, obs, state


def test_the_edge_budget_is_the_tables_most_visible_edges_and_all_edges_when_traced():
    import jax

    from vehrecon_jax.energy.wireframe import edge_budget

    model, _, _ = _template_scene(0)
    table = np.asarray(model.visibility_edges)
    assert edge_budget(model) == table.sum(axis=-1).max() < model.edges.shape[0]
    seen = jax.jit(lambda m: jnp.zeros(edge_budget(m)))(model).shape[0]
    assert seen == model.edges.shape[0]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 12))
def test_visible_first_gathers_every_edge_of_a_side_in_order(seed, n_active):
    from vehrecon_jax.energy.wireframe import visible_first

    rng = np.random.default_rng(seed)
    in_side = np.zeros((20, 4), bool)
    active = np.sort(rng.choice(20, n_active, replace=False))
    in_side[active, rng.integers(0, 4, n_active)] = True
    order = np.asarray(visible_first(jnp.asarray(in_side), 12))
    assert order.shape == (12,)
    np.testing.assert_array_equal(order[:n_active], active)
    assert not in_side[order[n_active:]].any()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_scan_over_visible_edges_equals_the_scan_over_all_edges(seed, monkeypatch):
    """The sampler closes over its model, so the term scans only the table's budget of edges;
    the value must be bit for bit the one of the scan over every edge, the gradient equal."""
    import jax

    from vehrecon_jax.energy import wireframe

    model, obs, state = _template_scene(seed)

    def value_and_grad():
        bound = jax.jit(jax.value_and_grad(lambda s, o: wireframe_bhattacharyya(s, o, model, CFG)))
        return bound(perturb(state, seed, 0.3), obs)

    compact_value, compact_grad = value_and_grad()
    monkeypatch.setattr(wireframe, "edge_budget", lambda m: int(m.edges.shape[0]))
    full_value, full_grad = value_and_grad()
    assert float(full_value) < 0.0
    assert float(compact_value) == float(full_value)
    leaves = zip(
        jax.tree_util.tree_leaves(compact_grad), jax.tree_util.tree_leaves(full_grad), strict=True
    )
    for a, b in leaves:
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
