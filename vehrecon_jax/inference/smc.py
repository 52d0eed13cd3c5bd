"""Sequential Monte Carlo search for the minimum-energy vehicle state (paper, "Inference").

The sampler, as the paper describes it ("Initialisation", "Resampling", "Final result"; settings
from "Parameter setting": n_p = 200, n_it = 10, n_b = 10), with w_0 the initial interval
half-widths (+-1.5 m for both position coordinates, +-180 deg for the heading, +-3 for every shape
coefficient) and j the iteration::

    population 0   the initial particle s_0^1 and n_p - 1 particles drawn uniformly in
                   s_0^1 +- w_0; all evaluated
    for j = 1..n_it
        seeds      the n_b lowest-energy particles of population j - 1
        w_j        = 0.85^j w_0
        population j  n_p / n_b offspring per seed, uniform in seed +- w_j, heading wrapped
                   to [-pi, pi); all n_p evaluated with ONE vmapped energy call
    result         the lowest-energy particle of population n_it ("Final result");
                   the lowest energy of any population is kept as well (``best_*``)

That is n_p (n_it + 1) energy evaluations, 2,200 at the paper's settings.

One reading of the paper is ours and is switchable (``SMCConfig.keep_seeds``, default on): the
paper says the n_b best particles are "introduced as seed particles" of the next iteration; we
keep each seed itself as the first of its N_j = n_p / n_b offspring (a zero offset), and s_0^1
as the first particle of population 0. Then the best energy of the population never increases
from one iteration to the next, so the final result is never worse than the initial particle.
With ``keep_seeds = False`` all offspring are fresh draws.

Beyond the paper, ``SMCConfig.seed_separation > 0`` replaces the lowest-n_b seeds by
:func:`separated_seeds` (lowest energy first, then only particles at least that many half-widths
away from the seeds chosen so far). Measured on a front/back-ambiguous energy: the paper's
selection keeps both modes among the seeds to the last iteration in about half of the runs,
separation 1 in all (``tests/inference/test_smc.py``). Off by default.

Also beyond the paper, ``SMCConfig.front_back_seeds`` keeps both front/back hypotheses alive
inside the sampler (:func:`front_back_seeds`): each iteration takes half of its seeds from the
particles heading within 90 degrees of the population's best and half from the others, so the
hypothesis turned by about 180 degrees is refined as long as the leading one and the last
population's lowest energy decides between them. Off by default.

Also beyond the paper, the same budget can be spent on a longer schedule
(``config.LONG_SCHEDULE``: n_p = 100, n_it = 20, 2,100 evaluations;
``experiments/configs/schedules/long.toml``): the last population is then drawn within
0.85^19 w_0 (+-0.06 m, +-7 deg) of its seeds instead of 0.85^9 w_0 (+-0.35 m, +-42 deg), narrow
enough for the keypoint term's wells. On the recovery scenes it turns the paper's 4-8/10 within
0.25 m into 10/10 (``tests/inference/test_recovery.py``); the defaults stay the paper's.

Energies enter only through ``energy(state) -> scalar`` (a closure over the observation, built
by :func:`run_smc` from ``energy_fn(state, obs)``). NaN energies are treated as +inf so that a
broken particle can never become a seed. Everything here is pure and jittable: the particles are
one vmapped call, the iterations one ``lax.scan``, the only Python loop runs over the three
fields of :class:`~vehrecon_jax.state.VehicleState`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.state import VehicleState

#: ``energy(state) -> scalar`` for one unbatched state.
Energy = Callable[[VehicleState], jnp.ndarray]
#: ``energy_fn(state, obs) -> scalar``: the one coupling between sampler and energies.
EnergyFn = Callable[[VehicleState, object], jnp.ndarray]


class SMCState(NamedTuple):
    """Everything the sampler carries from one iteration to the next.

    Attributes:
      particles: the population, a VehicleState with a leading particle axis (n_p, ...).
      energies: (n_p,) energies of ``particles`` (NaN replaced by +inf).
      half_widths: VehicleState without particle axis: the half-widths w_j of the uniform
        intervals that drew ``particles`` (translation (2,), heading (), shape (n_s,)).
      iteration: int32 j of ``particles`` (0 for the initial population).
      best_particle, best_energy: the lowest energy of any population so far.
      population_best_particle, population_best_energy: the lowest energy of ``particles``;
        after the last iteration this is the paper's result.
    """

    particles: VehicleState
    energies: jnp.ndarray
    half_widths: VehicleState
    iteration: jnp.ndarray
    best_particle: VehicleState
    best_energy: jnp.ndarray
    population_best_particle: VehicleState
    population_best_energy: jnp.ndarray


class SMCTrace(NamedTuple):
    """Per-iteration record of a run (leading axis n_it, iterations j = 1..n_it).

    Attributes:
      seeds, seed_energies: the n_b seeds iteration j drew from (the lowest of population j-1),
        lowest first: (n_it, n_b, ...) and (n_it, n_b).
      population_best_energy, best_energy: (n_it,) after iteration j.
      half_widths: w_j, VehicleState with leading axis n_it.
    """

    seeds: VehicleState
    seed_energies: jnp.ndarray
    population_best_energy: jnp.ndarray
    best_energy: jnp.ndarray
    half_widths: VehicleState


def wrap_heading(heading):
    """Wraps to [-pi, pi), strictly, leaving angles already inside bit-identical.

    ``(x + pi) % 2pi - pi`` alone perturbs about a fifth of the in-range float32 angles by an
    ulp (measured), so a kept seed would no longer equal itself; the extra ``where`` guards
    the half-open upper end against rounding.
    """
    wrapped = (heading + jnp.pi) % (2 * jnp.pi) - jnp.pi
    wrapped = jnp.where(wrapped >= jnp.pi, wrapped - 2 * jnp.pi, wrapped)
    inside = (heading >= -jnp.pi) & (heading < jnp.pi)
    return jnp.where(inside, heading, wrapped)


def interval_half_widths(config: SMCConfig, n_shape: int, iteration=0) -> VehicleState:
    """``w_j = shrink^j w_0`` (paper: 0.85^j), w_0 = (1.5 m, 1.5 m), 180 deg, 3 (defaults)."""
    factor = jnp.power(jnp.float32(config.shrink), jnp.asarray(iteration, jnp.float32))
    return VehicleState(
        translation=jnp.full((2,), config.position_interval_m, jnp.float32) * factor,
        heading=jnp.float32(jnp.deg2rad(config.heading_interval_deg)) * factor,
        shape=jnp.full((n_shape,), config.shape_interval, jnp.float32) * factor,
    )


def unit_noise(key, n_particles: int, n_dims: int) -> jnp.ndarray:
    """(n_particles, n_dims) uniform in [-1, 1): the random numbers of one population.

    One generator call per population, for all fields at once (each threefry instance costs
    about a second of compile time on these machines).
    """
    return jax.random.uniform(key, (n_particles, n_dims), jnp.float32, -1.0, 1.0)


def state_dims(state: VehicleState) -> int:
    """Scalars per particle: 2 + 1 + n_s."""
    return sum(math.prod(leaf.shape[1:]) for leaf in jax.tree_util.tree_leaves(state))


def offspring_from_noise(
    unit, seeds: VehicleState, half_widths: VehicleState, keep_seeds: bool
) -> VehicleState:
    """Offspring ``seed + unit * half_widths`` for (n_seeds * n_per_seed, n_dims) noise ``unit``.

    Offspring ``k * n_per_seed + i`` belongs to seed ``k`` (seed-major order). With
    ``keep_seeds`` offspring ``i = 0`` of every seed is the seed itself. The heading is wrapped
    to [-pi, pi).
    """
    leaves, treedef = jax.tree_util.tree_flatten(seeds)
    width_leaves = treedef.flatten_up_to(half_widths)
    n_seeds = leaves[0].shape[0]
    n_per_seed = unit.shape[0] // n_seeds
    unit = unit.reshape(n_seeds, n_per_seed, unit.shape[-1])
    if keep_seeds:
        unit = unit.at[:, 0].set(0.0)
    children, start = [], 0
    for seed, width in zip(leaves, width_leaves, strict=True):
        event = seed.shape[1:]
        size = math.prod(event)
        offset = unit[..., start : start + size].reshape((n_seeds, n_per_seed, *event))
        start += size
        child = seed[:, None] + offset.astype(seed.dtype) * width
        children.append(child.reshape((n_seeds * n_per_seed, *event)))
    offspring = jax.tree_util.tree_unflatten(treedef, children)
    return offspring._replace(heading=wrap_heading(offspring.heading))


def draw_offspring(
    key, seeds: VehicleState, half_widths: VehicleState, n_per_seed: int, keep_seeds: bool
) -> VehicleState:
    """``n_per_seed`` particles per seed, uniform in ``seed +- half_widths`` (see
    :func:`offspring_from_noise` for order and ``keep_seeds``)."""
    n_seeds = jax.tree_util.tree_leaves(seeds)[0].shape[0]
    unit = unit_noise(key, n_seeds * n_per_seed, state_dims(seeds))
    return offspring_from_noise(unit, seeds, half_widths, keep_seeds)


def evaluate(energy: Energy, particles: VehicleState) -> jnp.ndarray:
    """All particles in one vmapped call; NaN -> +inf (never a seed, never the result)."""
    energies = jax.vmap(energy)(particles).astype(jnp.float32)
    return jnp.where(jnp.isnan(energies), jnp.inf, energies)


def select_seeds(particles: VehicleState, energies, n_seeds: int):
    """The ``n_seeds`` lowest-energy particles, lowest first, and their energies."""
    negated, index = lax.top_k(-energies, n_seeds)
    return jax.tree_util.tree_map(lambda x: x[index], particles), -negated


def separated_seeds(
    particles: VehicleState, energies, n_seeds: int, half_widths: VehicleState, separation: float
):
    """Seeds that keep apart (beyond the paper; ``SMCConfig.seed_separation`` > 0).

    Greedy: the lowest-energy particle first; then, each time, the lowest-energy particle whose
    distance to every seed chosen so far is at least ``separation``, the distance being the
    largest coordinate difference in units of the current half-widths (Chebyshev; heading
    difference wrapped). When no particle is that far any more, the lowest-energy particles not
    yet chosen fill the remaining places. The paper's plain top-n_b selection can hand all seeds
    to one mode once it leads; this keeps distinct modes among the seeds. Returns seeds and
    energies in the order chosen.
    """
    n_particles = energies.shape[0]
    widths = jax.tree_util.tree_map(lambda w: jnp.maximum(w, 1e-12), half_widths)

    def distance_to(index):
        seed = _take(particles, index)
        dt = jnp.max(jnp.abs(particles.translation - seed.translation) / widths.translation, -1)
        dh = jnp.abs(wrap_heading(particles.heading - seed.heading)) / widths.heading
        dg = jnp.max(jnp.abs(particles.shape - seed.shape) / widths.shape, -1, initial=0.0)
        return jnp.maximum(jnp.maximum(dt, dh), dg)

    def pick(k, carry):
        chosen, far, unused = carry
        lowest_far = jnp.argmin(jnp.where(far, energies, jnp.inf))
        lowest_unused = jnp.argmin(jnp.where(unused, energies, jnp.inf))
        index = jnp.where(jnp.any(far & unused), lowest_far, lowest_unused)
        unused = unused.at[index].set(False)
        far = far & unused & (distance_to(index) >= separation)
        return chosen.at[k].set(index), far, unused

    start = (
        jnp.zeros(n_seeds, jnp.int32),
        jnp.ones(n_particles, bool),
        jnp.ones(n_particles, bool),
    )
    chosen, _, _ = lax.fori_loop(0, n_seeds, pick, start)
    return _take(particles, chosen), energies[chosen]


def front_back_seeds(particles: VehicleState, energies, n_seeds: int):
    """Seeds from both heading hemispheres (beyond the paper; ``SMCConfig.front_back_seeds``).

    With ``theta*`` the heading of the lowest-energy particle, the particles with
    ``|wrap(theta - theta*)| < pi/2`` form one hypothesis and the rest the other (the vehicle
    turned front to back); the ``n_seeds / 2`` lowest-energy particles of each become seeds,
    lowest first within each half (the leading hypothesis's half first). A hemisphere with fewer
    particles than places fills them with its members of infinite energy, i.e. others of the
    population, as :func:`select_seeds` would. Returns the seeds and their true energies.
    """
    half = n_seeds // 2
    lead = particles.heading[jnp.argmin(energies)]
    same = jnp.abs(wrap_heading(particles.heading - lead)) < jnp.pi / 2
    _, first = lax.top_k(-jnp.where(same, energies, jnp.inf), half)
    _, second = lax.top_k(-jnp.where(same, jnp.inf, energies), half)
    index = jnp.concatenate([first, second])
    return _take(particles, index), energies[index]


def _take(particles: VehicleState, index) -> VehicleState:
    return jax.tree_util.tree_map(lambda x: x[index], particles)


def _with_bests(state: SMCState) -> SMCState:
    """Fills the population best and updates the best ever from ``particles``/``energies``."""
    index = jnp.argmin(state.energies)
    population_best = _take(state.particles, index)
    population_energy = state.energies[index]
    better = population_energy < state.best_energy
    best = jax.tree_util.tree_map(
        lambda new, old: jnp.where(better, new, old), population_best, state.best_particle
    )
    return state._replace(
        best_particle=best,
        best_energy=jnp.where(better, population_energy, state.best_energy),
        population_best_particle=population_best,
        population_best_energy=population_energy,
    )


def _as_state(particle: VehicleState) -> VehicleState:
    return VehicleState(
        jnp.asarray(particle.translation, jnp.float32),
        wrap_heading(jnp.asarray(particle.heading, jnp.float32)),
        jnp.asarray(particle.shape, jnp.float32),
    )


def _noise(key_or_noise, n_particles: int, n_dims: int) -> jnp.ndarray:
    """The (n_p, n_dims) unit noise of one population: drawn from a PRNG key, or given."""
    if jnp.issubdtype(key_or_noise.dtype, jnp.floating):  # typed and uint32 keys are not
        noise = jnp.asarray(key_or_noise, jnp.float32)
        if noise.shape != (n_particles, n_dims):
            raise ValueError(f"noise of shape {noise.shape}, expected {(n_particles, n_dims)}")
        return noise
    return unit_noise(key_or_noise, n_particles, n_dims)


def init(
    key_or_noise, initial_particle: VehicleState, energy: Energy, config: SMCConfig
) -> SMCState:
    """Population 0: n_p particles uniform in ``s_0^1 +- w_0`` (s_0^1 first if keep_seeds).

    ``key_or_noise``: a PRNG key, or the population's (n_p, 3 + n_s) unit noise in [-1, 1]
    (what :func:`run_smc` draws for all populations up front).
    """
    initial_particle = _as_state(initial_particle)
    seeds = jax.tree_util.tree_map(lambda x: x[None], initial_particle)
    unit = _noise(key_or_noise, config.n_particles, state_dims(seeds))
    widths = interval_half_widths(config, initial_particle.shape.shape[-1], 0)
    particles = offspring_from_noise(unit, seeds, widths, config.keep_seeds)
    state = SMCState(
        particles=particles,
        energies=evaluate(energy, particles),
        half_widths=widths,
        iteration=jnp.int32(0),
        best_particle=initial_particle,
        best_energy=jnp.float32(jnp.inf),
        population_best_particle=initial_particle,
        population_best_energy=jnp.float32(jnp.inf),
    )
    return _with_bests(state)


def step(
    key_or_noise, state: SMCState, energy: Energy, config: SMCConfig
) -> tuple[SMCState, SMCTrace]:
    """One resampling iteration j = ``state.iteration + 1``: ``(state, info)``, blackjax-style.

    Pure, one vmapped energy call, and the body of :func:`run_smc`'s ``lax.scan`` (the only
    path of an iteration). ``key_or_noise`` as in :func:`init`. ``info`` is iteration j's
    record (an :class:`SMCTrace` without the leading axis, which the scan adds).
    """
    unit = _noise(key_or_noise, state.energies.shape[0], state_dims(state.particles))
    if config.seed_separation > 0:
        seeds, seed_energies = separated_seeds(
            state.particles,
            state.energies,
            config.n_seeds,
            state.half_widths,
            config.seed_separation,
        )
    elif config.front_back_seeds:
        seeds, seed_energies = front_back_seeds(state.particles, state.energies, config.n_seeds)
    else:
        seeds, seed_energies = select_seeds(state.particles, state.energies, config.n_seeds)
    iteration = state.iteration + 1
    widths = interval_half_widths(config, state.particles.shape.shape[-1], iteration)
    particles = offspring_from_noise(unit, seeds, widths, config.keep_seeds)
    new = _with_bests(
        state._replace(
            particles=particles,
            energies=evaluate(energy, particles),
            half_widths=widths,
            iteration=iteration,
        )
    )
    info = SMCTrace(seeds, seed_energies, new.population_best_energy, new.best_energy, widths)
    return new, info


def run_smc(
    key, initial_particle: VehicleState, energy_fn: EnergyFn, obs, config: SMCConfig
) -> tuple[SMCState, SMCTrace]:
    """The whole sampler for one vehicle: :func:`init` then ``n_it`` :func:`step` in a scan.

    Pure and jittable (``energy_fn`` and ``config`` static). Bit-identical to calling
    ``init(k_0)`` and ``step(k_j)`` by hand with ``k_0, ..., k_n_it = split(key, n_it + 1)``;
    the random numbers of all populations are drawn in one vmapped call up front. Returns the
    final state (its ``population_best_particle`` is the paper's result) and the trace.
    """

    def energy(state):
        return energy_fn(state, obs)

    n_dims = state_dims(jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], initial_particle))
    keys = jax.random.split(key, config.n_iterations + 1)
    noise = jax.vmap(lambda k: unit_noise(k, config.n_particles, n_dims))(keys)
    state = init(noise[0], initial_particle, energy, config)
    return lax.scan(lambda carry, unit: step(unit, carry, energy, config), state, noise[1:])


def energy_evaluations(config: SMCConfig) -> int:
    """Energy evaluations of one run: n_p (n_it + 1) (2,200 at the paper's settings)."""
    return config.n_particles * (config.n_iterations + 1)
