"""The sampler on analytic energies: determinism, recovery, intervals, seeds, modes, NaN."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.inference.smc import (
    draw_offspring,
    energy_evaluations,
    front_back_seeds,
    init,
    interval_half_widths,
    run_smc,
    select_seeds,
    separated_seeds,
    state_dims,
    step,
    unit_noise,
    wrap_heading,
)
from vehrecon_jax.state import VehicleState

CONFIG = SMCConfig()
TARGET_T = np.array([12.0, -3.0], np.float32)
TARGET_HEADING = np.float32(np.pi - 0.03)  # just below +pi: the wrap-around case
TARGET_SHAPE = np.array([0.5, -1.0, 1.5], np.float32)
OBS = (jnp.asarray(TARGET_T), jnp.asarray(TARGET_HEADING), jnp.asarray(TARGET_SHAPE))


def bowl(state, obs):
    """A quadratic bowl in t and gamma, a cosine bowl in theta: unique minimum 0 at obs."""
    t, heading, shape = obs
    return (
        jnp.sum((state.translation - t) ** 2) / 0.1**2
        + (1 - jnp.cos(state.heading - heading)) / 0.05**2
        + jnp.sum((state.shape - shape) ** 2) / 0.5**2
    )


def front_back(state, obs):
    """Two equally deep modes, theta* and theta* + pi (the front/back ambiguity of a car)."""
    t, heading, shape = obs
    heading_term = jnp.minimum(
        1 - jnp.cos(state.heading - heading), 1 + jnp.cos(state.heading - heading)
    )
    return (
        jnp.sum((state.translation - t) ** 2) / 0.1**2
        + heading_term / 0.05**2
        + jnp.sum((state.shape - shape) ** 2) / 0.5**2
    )


def nan_left(state, obs):
    """The bowl, but NaN for every particle left of y = -3.2 (a broken energy region)."""
    return jnp.where(state.translation[1] < -3.2, jnp.nan, bowl(state, obs))


run_jit = jax.jit(run_smc, static_argnames=("energy_fn", "config"))
run_many = jax.jit(jax.vmap(run_smc, in_axes=(0, None, None, None, None)), static_argnums=(2, 4))


def start(heading=-np.pi + 0.05):
    """The initial particle: 1.3 m off, heading across the +-pi wrap from the target."""
    return VehicleState.create(TARGET_T + np.array([1.0, -0.8]), heading, np.zeros(3))


def heading_error(heading, target):
    return np.abs(np.asarray(wrap_heading(jnp.asarray(heading) - target)))


def assert_trees_equal(a, b):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_same_key_is_bit_identical_and_other_keys_differ():
    first = run_jit(jax.random.key(3), start(), bowl, OBS, CONFIG)
    again = run_jit(jax.random.key(3), start(), bowl, OBS, CONFIG)
    assert_trees_equal(first, again)
    other = run_jit(jax.random.key(4), start(), bowl, OBS, CONFIG)
    assert not np.array_equal(
        np.asarray(first[0].particles.translation), np.asarray(other[0].particles.translation)
    )


@pytest.mark.parametrize("initial_heading", [-np.pi + 0.05, 0.0])
def test_recovers_bowl_minimum_across_the_heading_wrap(initial_heading):
    keys = jax.random.split(jax.random.key(7), 10)
    final, _ = run_many(keys, start(initial_heading), bowl, OBS, CONFIG)
    result = final.population_best_particle
    t_error = np.linalg.norm(np.asarray(result.translation) - TARGET_T, axis=1)
    h_error = np.degrees(heading_error(result.heading, TARGET_HEADING))
    g_error = np.linalg.norm(np.asarray(result.shape) - TARGET_SHAPE, axis=1)
    # Measured over 50 keys: t max 0.17 m, heading max 7.8 deg, gamma max 1.0 (medians 0.08 m,
    # 2 deg, 0.5). Without the shrinking (shrink = 1) the t median is 0.27 m: this would fail.
    assert t_error.max() < 0.25 and np.median(t_error) < 0.12, t_error
    assert h_error.max() < 10.0 and np.median(h_error) < 4.0, h_error
    assert g_error.max() < 1.2, g_error
    for leaf in jax.tree_util.tree_leaves(final):
        assert np.all(np.isfinite(np.asarray(leaf)) | np.isinf(np.asarray(leaf)))
    headings = np.asarray(final.particles.heading)
    assert headings.min() >= -np.pi and headings.max() < np.pi


def test_population_best_never_increases_and_beats_the_initial_particle():
    final, trace = run_jit(jax.random.key(11), start(), bowl, OBS, CONFIG)
    keys = jax.random.split(jax.random.key(11), CONFIG.n_iterations + 1)
    initial_state = init(keys[0], start(), lambda s: bowl(s, OBS), CONFIG)
    energies = np.concatenate(
        [[float(initial_state.population_best_energy)], np.asarray(trace.population_best_energy)]
    )
    assert np.all(np.diff(energies) <= 0), energies
    assert float(final.population_best_energy) <= float(bowl(start(), OBS))
    assert float(final.best_energy) == float(np.min(energies))
    assert np.all(np.asarray(final.energies) >= float(final.population_best_energy))
    # s_0^1 is particle 0 of population 0 (keep_seeds), evaluated there.
    np.testing.assert_allclose(
        float(initial_state.energies[0]), float(bowl(start(), OBS)), rtol=1e-6
    )


def bowl_at_target(state):
    return bowl(state, OBS)


def test_run_equals_init_then_steps_by_hand():
    """lax.scan over the iterations, noise drawn up front, is the manual init/step loop."""
    config = dataclasses.replace(CONFIG, n_iterations=3)
    final, trace = run_jit(jax.random.key(12), start(), bowl, OBS, config)
    keys = jax.random.split(jax.random.key(12), config.n_iterations + 1)
    init_jit = jax.jit(init, static_argnames=("energy", "config"))
    step_jit = jax.jit(step, static_argnames=("energy", "config"))
    state = init_jit(keys[0], start(), bowl_at_target, config)
    for j in range(1, config.n_iterations + 1):
        state, _ = step_jit(keys[j], state, bowl_at_target, config)
        # Separately compiled programs may fuse, hence round, differently: equal to ulps.
        np.testing.assert_allclose(
            np.asarray(trace.best_energy[j - 1]), np.asarray(state.best_energy), rtol=1e-6
        )
    for got, want in zip(
        jax.tree_util.tree_leaves(final.particles),
        jax.tree_util.tree_leaves(state.particles),
        strict=True,
    ):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(final.energies), np.asarray(state.energies), rtol=1e-5)


def test_intervals_shrink_by_085_per_iteration():
    _, trace = run_jit(jax.random.key(0), start(), bowl, OBS, CONFIG)
    j = np.arange(1, CONFIG.n_iterations + 1)
    np.testing.assert_allclose(np.asarray(trace.half_widths.heading), np.pi * 0.85**j, rtol=1e-5)
    np.testing.assert_allclose(
        np.asarray(trace.half_widths.translation),
        np.repeat((1.5 * 0.85**j)[:, None], 2, 1),
        rtol=1e-5,
    )
    np.testing.assert_allclose(
        np.asarray(trace.half_widths.shape), np.repeat((3.0 * 0.85**j)[:, None], 3, 1), rtol=1e-5
    )
    assert energy_evaluations(CONFIG) == 2200


def _population(key, n=CONFIG.n_particles):
    """A random evaluated population to step from."""
    k1, k2, k3 = jax.random.split(key, 3)
    particles = VehicleState(
        jax.random.normal(k1, (n, 2)) + TARGET_T,
        jax.random.uniform(k2, (n,), minval=-np.pi, maxval=np.pi),
        jax.random.normal(k3, (n, 3)),
    )
    energies = jax.vmap(lambda s: bowl(s, OBS))(particles)
    widths = interval_half_widths(CONFIG, 3, 2)
    return init(key, start(), lambda s: bowl(s, OBS), CONFIG)._replace(
        particles=particles, energies=energies, half_widths=widths, iteration=jnp.int32(2)
    )


@pytest.mark.parametrize("keep_seeds", [True, False])
def test_step_draws_n_p_over_n_b_offspring_per_seed_within_the_shrunk_interval(keep_seeds):
    config = dataclasses.replace(CONFIG, keep_seeds=keep_seeds)
    state = _population(jax.random.key(5))
    new, _ = step(jax.random.key(6), state, lambda s: bowl(s, OBS), config)
    assert int(new.iteration) == 3
    n_b, per_seed = config.n_seeds, config.n_particles // config.n_seeds
    order = np.argsort(np.asarray(state.energies))[:n_b]
    seeds = jax.tree_util.tree_map(lambda x: np.asarray(x)[order], state.particles)
    widths = interval_half_widths(config, 3, 3)
    children = jax.tree_util.tree_map(
        lambda x: np.asarray(x).reshape((n_b, per_seed) + x.shape[1:]), new.particles
    )
    dt = np.abs(children.translation - seeds.translation[:, None])
    dh = heading_error(children.heading, seeds.heading[:, None])
    dg = np.abs(children.shape - seeds.shape[:, None])
    tolerance = 1e-5
    assert np.all(dt <= np.asarray(widths.translation) + tolerance)
    assert np.all(dh <= float(widths.heading) + tolerance)
    assert np.all(dg <= np.asarray(widths.shape) + tolerance)
    # The draws fill the interval (not a degenerate sampler): spread close to the width.
    assert dt.max() > 0.9 * float(widths.translation[0])
    assert dh.max() > 0.9 * float(widths.heading)
    is_seed = np.all(dt == 0, axis=-1) & (dh == 0) & np.all(dg == 0, axis=-1)
    if keep_seeds:
        assert np.all(is_seed[:, 0]) and not np.any(is_seed[:, 1:])
    else:
        assert not np.any(is_seed)
    np.testing.assert_allclose(
        np.asarray(new.energies),
        np.asarray(jax.vmap(lambda s: bowl(s, OBS))(new.particles)),
        rtol=1e-6,
    )


def test_select_seeds_takes_the_lowest_energies():
    energies = jnp.array([5.0, 1.0, jnp.inf, 0.5, 3.0, 2.0])
    particles = VehicleState(jnp.zeros((6, 2)), jnp.arange(6.0), jnp.zeros((6, 3)))
    seeds, seed_energies = select_seeds(particles, energies, 3)
    np.testing.assert_array_equal(np.asarray(seeds.heading), [3.0, 1.0, 5.0])
    np.testing.assert_array_equal(np.asarray(seed_energies), [0.5, 1.0, 2.0])


def test_nan_energies_never_become_seeds_or_the_result():
    final, trace = run_jit(jax.random.key(2), start(), nan_left, OBS, CONFIG)
    assert np.all(np.isfinite(np.asarray(trace.seed_energies)))
    assert np.all(np.asarray(trace.seeds.translation[..., 1]) >= -3.2)
    assert np.isfinite(float(final.population_best_energy))
    assert float(final.population_best_particle.translation[1]) >= -3.2
    assert np.any(np.isinf(np.asarray(final.energies)))  # NaN particles were drawn: as +inf


def test_seeds_keep_both_modes_of_a_front_back_ambiguity_alive():
    """Front/back ambiguity: two equally deep heading modes pi apart.

    Measured over 50 keys, fraction of runs with both modes among the seeds of iteration
    j = 1..10. Paper (n_b = 10, lowest-n_b seeds): 1.0 1.0 1.0 0.98 0.92 0.80 0.76 0.70 0.58 0.52
    (n_b = 20 keeps them longer, n_b = 5 shorter). With ``seed_separation = 1`` (beyond the
    paper): 1.0 in every iteration, for a median final energy on the unimodal bowl of 3.4
    instead of 2.3. So the paper's seeds keep several modes alive through the first iterations;
    at its settings both reach the last iteration in about half of the runs, because the
    lowest-n_b selection has no diversity term; separated seeds keep both.
    """
    keys = jax.random.split(jax.random.key(1), 20)

    def alive(**changes):
        config = dataclasses.replace(CONFIG, **changes)
        _, trace = run_many(keys, start(0.0), front_back, OBS, config)
        h = np.asarray(trace.seeds.heading)  # (runs, n_it, n_b)
        near_a = heading_error(h, TARGET_HEADING) < 0.6
        near_b = heading_error(h, TARGET_HEADING + np.pi) < 0.6
        return np.mean(near_a.any(-1) & near_b.any(-1), axis=0)  # per iteration

    paper, separated = alive(), alive(seed_separation=1.0)
    assert np.all(paper[:3] >= 0.8), paper
    assert np.all(separated >= 0.9), separated


def broad_and_narrow(state, obs):
    """A wide shallow heading well at theta* + pi (minimum 0) and a narrow deep one at theta*
    (minimum -2): the early populations find the wide one first, the energy prefers the other."""
    t, heading, shape = obs
    d = state.heading - heading
    heading_term = jnp.minimum((1 + jnp.cos(d)) / 0.5**2, (1 - jnp.cos(d)) / 0.1**2 - 2.0)
    return (
        jnp.sum((state.translation - t) ** 2) / 0.1**2
        + heading_term
        + jnp.sum((state.shape - shape) ** 2) / 0.5**2
    )


def test_front_back_seeds_take_half_from_each_heading_hemisphere():
    """Hand-made population: the best heads 0.1; hemisphere of the best = |dtheta| < pi/2."""
    heading = jnp.array([0.1, 3.0, 0.5, -3.0, 1.5, 2.0, -1.0])
    energies = jnp.array([0.0, 1.0, 0.2, 0.5, 3.0, 0.1, 0.3])
    particles = VehicleState(jnp.zeros((7, 2)), heading, jnp.zeros((7, 3)))
    seeds, seed_energies = front_back_seeds(particles, energies, 4)
    # same side as 0.1: 0.1 (0.0), 0.5 (0.2), -1.0 (0.3), 1.5 (3.0); turned: 2.0 (0.1),
    # -3.0 (0.5), 3.0 (1.0)
    np.testing.assert_array_equal(np.asarray(seeds.heading), np.float32([0.1, 0.5, 2.0, -3.0]))
    np.testing.assert_array_equal(np.asarray(seed_energies), np.float32([0.0, 0.2, 0.1, 0.5]))
    plain, _ = select_seeds(particles, energies, 4)
    np.testing.assert_array_equal(np.asarray(plain.heading), np.float32([0.1, 2.0, 0.5, -1.0]))


def test_front_back_seeds_keep_both_modes_and_let_the_energy_choose():
    """Beyond the paper (``front_back_seeds``). Measured over these 20 keys: on the two equally
    deep modes both stay among the seeds in every iteration of every run (paper: 0.4 of the runs
    at the last iteration); on broad-and-narrow the deeper narrow mode is the result in 0.95 of
    the runs (paper 0.25, seed_separation = 1: 0.8). The price on the unimodal bowl: median final
    energy 2.9 instead of 2.0 (half the seeds refine the other hemisphere)."""
    keys = jax.random.split(jax.random.key(1), 20)
    config = dataclasses.replace(CONFIG, front_back_seeds=True)
    _, trace = run_many(keys, start(0.0), front_back, OBS, config)
    h = np.asarray(trace.seeds.heading)
    near_a = heading_error(h, TARGET_HEADING) < 0.6
    near_b = heading_error(h, TARGET_HEADING + np.pi) < 0.6
    assert np.all(near_a.any(-1) & near_b.any(-1))
    found = {}
    for name, cfg in (("paper", CONFIG), ("front_back", config)):
        final, _ = run_many(keys, start(0.0), broad_and_narrow, OBS, cfg)
        heading = np.asarray(final.population_best_particle.heading)
        found[name] = np.mean(heading_error(heading, TARGET_HEADING) < 0.3)
    assert found["front_back"] >= 0.9 and found["paper"] <= 0.5, found


def test_front_back_seeds_need_an_even_seed_count():
    with pytest.raises(ValueError, match="even"):
        SMCConfig(n_particles=200, n_seeds=5, front_back_seeds=True)


def test_separated_seeds_take_both_clusters_then_fill_with_the_lowest():
    translation = jnp.array([[0.0, 0.0], [0.01, 0.0], [0.02, 0.0], [5.0, 0.0], [5.01, 0.0]])
    particles = VehicleState(translation, jnp.zeros(5), jnp.zeros((5, 3)))
    energies = jnp.array([0.0, 0.1, 0.2, 1.0, 1.1])
    widths = VehicleState(jnp.ones(2), jnp.float32(1.0), jnp.ones(3))
    seeds, seed_energies = separated_seeds(particles, energies, 3, widths, 1.0)
    np.testing.assert_array_equal(np.asarray(seed_energies), np.float32([0.0, 1.0, 0.1]))
    plain, plain_energies = select_seeds(particles, energies, 3)
    np.testing.assert_array_equal(np.asarray(plain_energies), np.float32([0.0, 0.1, 0.2]))
    far_apart, energies_far = separated_seeds(particles, energies, 3, widths, 100.0)
    np.testing.assert_array_equal(np.asarray(energies_far), np.float32([0.0, 0.1, 0.2]))


def test_wrap_heading_leaves_in_range_angles_bit_identical():
    inside = jax.random.uniform(jax.random.key(0), (10000,), minval=-np.pi, maxval=np.pi)
    naive = (inside + jnp.pi) % (2 * jnp.pi) - jnp.pi
    assert np.any(np.asarray(naive) != np.asarray(inside))  # why the plain formula is not used
    np.testing.assert_array_equal(np.asarray(wrap_heading(inside)), np.asarray(inside))
    edges = []
    for centre in (np.pi, -np.pi, 3 * np.pi, -3 * np.pi):
        x = np.float32(centre)
        for direction in (np.float32(1e5), np.float32(-1e5)):
            y = x
            for _ in range(50):
                edges.append(y)
                y = np.nextafter(y, direction)
    wrapped = np.asarray(wrap_heading(jnp.array(edges, jnp.float32)))
    assert np.all(wrapped >= -np.float32(np.pi)) and np.all(wrapped < np.float32(np.pi))


@settings(max_examples=15)
@given(st.integers(0, 2**31 - 1), st.floats(0.01, 3.0))
def test_offspring_lie_within_their_seed_interval(seed, width):
    n_seeds = 3
    key = jax.random.key(seed)
    seeds = VehicleState(
        jax.random.normal(key, (n_seeds, 2)),
        jax.random.uniform(key, (n_seeds,), minval=-np.pi, maxval=np.pi),
        jax.random.normal(key, (n_seeds, 3)),
    )
    widths = VehicleState(jnp.full(2, width), jnp.float32(width), jnp.full(3, 2 * width))
    children = draw_offspring(jax.random.fold_in(key, 1), seeds, widths, 4, keep_seeds=False)
    kids = jax.tree_util.tree_map(
        lambda x: np.asarray(x).reshape((n_seeds, 4) + x.shape[1:]), children
    )
    assert np.all(np.abs(kids.translation - np.asarray(seeds.translation)[:, None]) <= width + 1e-5)
    assert np.all(heading_error(kids.heading, np.asarray(seeds.heading)[:, None]) <= width + 1e-5)
    assert np.all(np.abs(kids.shape - np.asarray(seeds.shape)[:, None]) <= 2 * width + 1e-5)


def test_step_from_a_key_is_the_step_from_its_noise_and_the_scan_body():
    """One path: ``step(key)`` = ``step(unit_noise(key))``, and its info is the trace's row."""
    config = dataclasses.replace(CONFIG, n_iterations=1)
    state = _population(jax.random.key(5))
    energy = lambda s: bowl(s, OBS)  # noqa: E731
    by_key, info_key = step(jax.random.key(6), state, energy, config)
    unit = unit_noise(jax.random.key(6), config.n_particles, state_dims(state.particles))
    by_noise, info_noise = step(unit, state, energy, config)
    for a, b in zip(
        jax.tree_util.tree_leaves((by_key, info_key)),
        jax.tree_util.tree_leaves((by_noise, info_noise)),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert float(info_key.best_energy) == float(by_key.best_energy)
    assert int(info_key.seed_energies.shape[0]) == config.n_seeds
    with pytest.raises(ValueError, match="noise of shape"):
        step(unit[:-1], state, energy, config)
