"""All vehicles of a frame in a few compiled calls: padding to shape buckets, vmap over vehicles.

Vehicles differ in the size of some observation arrays (most of all the number of 3D points).
To run a frame's vehicles as one ``vmap`` of :func:`~vehrecon_jax.inference.estimate.infer_vehicle`
their observations are padded to common shapes, and to avoid one compilation per frame the
shapes are rounded up to a few *buckets*:

- every *variable* axis (named by field in ``variable_axes``, e.g. ``{"points": 0, "point_mask":
  0}``) is zero-padded to the smallest of ``SMCConfig.point_buckets`` that holds the largest
  vehicle of the frame (beyond the largest bucket: the next multiple of it);
- the vehicles run in calls of bucket sizes (:func:`vehicle_chunks`): the largest of
  ``SMCConfig.vehicle_buckets`` that the remaining vehicles fill, then the next (5 vehicles run
  as 4 + 1, not as 8 of which 3 are padding); only a remainder smaller than every bucket is
  padded, by repeating its first vehicle (a valid observation, so the padding costs time but
  never produces NaN); padded vehicles are dropped from the results. The points are padded to
  the frame's bucket in every call, so a vehicle's arrays do not depend on how it was grouped.

Zero padding is neutral only if the observation marks valid entries with a mask that is padded
too (bool zeros are False); that is the observation's contract, not checked here. Every other
leaf must have the same shape for all vehicles.

Memory grows with vehicles x particles x the energy's temporaries (the wireframe term holds
pixels x edges x sides per particle), so ``SMCConfig.vehicle_batch_size`` vehicles run at once
under ``vmap`` and ``lax.map`` loops over such groups (0: all at once); same results.

``jax.jit`` caches one executable per (energy_fn, config, bucket shapes), so a run compiles once
per bucket. Vehicle ``i`` uses the key ``fold_in(key, i)``: its result does not depend on how
many other vehicles share the call or on the bucket it landed in (up to float reassociation,
which the elementwise sampler does not do).

The energy is called as ``energy_fn(state, observation)``, or ``energy_fn(state, (observation,
shared))`` when ``shared`` (e.g. the shape model, the same for all vehicles, not copied per
vehicle) is given.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial

import jax
import numpy as np

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.inference.estimate import InferenceResult, infer_vehicle
from vehrecon_jax.inference.smc import EnergyFn
from vehrecon_jax.state import VehicleState


def bucket_size(n: int, buckets: Sequence[int]) -> int:
    """The smallest bucket >= n; beyond the largest, the next multiple of the largest."""
    for bucket in buckets:
        if n <= bucket:
            return int(bucket)
    largest = int(buckets[-1])
    return -(-n // largest) * largest


def _leaf_name(path) -> str:
    entry = path[-1] if path else None
    for attribute in ("name", "key", "idx"):
        if hasattr(entry, attribute):
            return str(getattr(entry, attribute))
    return jax.tree_util.keystr(path)


#: The variable-size fields of :class:`vehrecon_jax.energy.observation.Observation` (names only:
#: inference does not import the energies) and the values their padding rows hold there.
OBSERVATION_VARIABLE_AXES = {"points": 0, "point_mask": 0, "point_sigma": 0}
OBSERVATION_PAD_VALUES = {"point_sigma": 1.0}


def _pad_axis(x: np.ndarray, size: int, axis: int, value=0) -> np.ndarray:
    widths = [(0, 0)] * x.ndim
    widths[axis] = (0, size - x.shape[axis])
    return np.pad(x, widths, constant_values=value)


def stack_observations(observations: Sequence, config):
    """The energy's :class:`~vehrecon_jax.energy.observation.Observation` s of several vehicles
    padded to the sampler's buckets of ``config`` (an ``SMCConfig``): points per vehicle as
    :func:`infer_vehicles` pads them, the vehicle count to one bucket (:func:`infer_vehicles`
    runs them in chunks, :func:`vehicle_chunks`; vehicles are independent under ``vmap``, so
    each vehicle's values are the same), so that a vmapped function of them compiles once per
    bucket.

    Returns:
      (batched observation, number of vehicles, padded number of vehicles).
    """
    batch, n_vehicles = stack_padded(
        observations,
        OBSERVATION_VARIABLE_AXES,
        config.point_buckets,
        config.vehicle_buckets,
        OBSERVATION_PAD_VALUES,
    )
    return batch, n_vehicles, bucket_size(n_vehicles, config.vehicle_buckets)


def vehicle_terms(terms_fn, states: VehicleState, observations: Sequence, config) -> list[dict]:
    """Per-vehicle values of ``terms_fn(states, batch) -> {name: (V,) array}`` (a jitted vmap
    over vehicles) at ``states`` (leading vehicle axis), the observations padded as
    :func:`stack_observations` pads them (so it compiles once per bucket, not once per point
    count); padded vehicles repeat the first and are dropped.

    Returns:
      one ``{name: float}`` per vehicle.
    """
    batch, n_vehicles, n_padded = stack_observations(observations, config)
    padded_states = jax.tree_util.tree_map(
        lambda x: np.concatenate([np.asarray(x)] + [np.asarray(x)[:1]] * (n_padded - len(x))),
        states,
    )
    values = jax.device_get(terms_fn(padded_states, batch))
    return [{name: float(v[i]) for name, v in values.items()} for i in range(n_vehicles)]


def stack_padded(
    observations: Sequence,
    variable_axes: Mapping[str, int],
    point_buckets: Sequence[int],
    vehicle_buckets: Sequence[int],
    pad_values: Mapping[str, float] | None = None,
):
    """Pads and stacks per-vehicle observations; returns (batched pytree, number of vehicles).

    ``pad_values`` gives the fill of a variable field (default 0, i.e. False for masks).

    Raises:
      ValueError: no observation, differing tree structures, or a non-variable leaf whose shape
        differs between vehicles.
    """
    if not observations:
        raise ValueError("stack_padded needs at least one observation")
    flat = [jax.tree_util.tree_flatten_with_path(o) for o in observations]
    treedef = flat[0][1]
    for _, other in flat[1:]:
        if other != treedef:
            raise ValueError("all observations must have the same tree structure")
    n_vehicles = len(observations)
    n_padded = bucket_size(n_vehicles, vehicle_buckets)
    stacked = []
    for position, (path, _) in enumerate(flat[0][0]):
        name = _leaf_name(path)
        leaves = [np.asarray(f[0][position][1]) for f in flat]
        if name in variable_axes:
            axis = variable_axes[name]
            size = bucket_size(max(x.shape[axis] for x in leaves), point_buckets)
            value = (pad_values or {}).get(name, 0)
            leaves = [_pad_axis(x, size, axis, value) for x in leaves]
        elif any(x.shape != leaves[0].shape for x in leaves):
            shapes = sorted({x.shape for x in leaves})
            raise ValueError(
                f"observation field {name!r} differs in shape between vehicles "
                f"({shapes}) but is not in variable_axes"
            )
        leaves += [leaves[0]] * (n_padded - n_vehicles)
        stacked.append(np.stack(leaves))
    return jax.tree_util.tree_unflatten(treedef, stacked), n_vehicles


def stack_states(states: Sequence[VehicleState], n_padded: int) -> VehicleState:
    """Stacks per-vehicle initial particles, repeating the first up to ``n_padded``."""
    states = list(states) + [states[0]] * (n_padded - len(states))
    return VehicleState(
        *(
            np.stack([np.asarray(f, np.float32) for f in field])
            for field in zip(*states, strict=True)
        )
    )


@partial(jax.jit, static_argnames=("energy_fn", "config"))
def _infer_batch(keys, initial_particles, observations, shared, energy_fn, config):
    if shared is None:

        def run(key, initial, observation):
            return infer_vehicle(key, initial, energy_fn, observation, config)
    else:

        def run(key, initial, observation):
            return infer_vehicle(key, initial, energy_fn, (observation, shared), config)

    if config.vehicle_batch_size == 0 or config.vehicle_batch_size >= keys.shape[0]:
        return jax.vmap(run)(keys, initial_particles, observations)
    return jax.lax.map(
        lambda args: run(*args),
        (keys, initial_particles, observations),
        batch_size=config.vehicle_batch_size,
    )


def vehicle_chunks(n: int, buckets: Sequence[int], batch_size: int) -> list[tuple[int, int, int]]:
    """How :func:`infer_vehicles` groups ``n`` vehicles: (first vehicle, vehicles, bucket) per
    call. Each call takes the largest bucket the remaining vehicles fill; a remainder below the
    smallest bucket is padded up to it. ``batch_size`` 0 (all at once) is one call padded to
    the bucket of ``n``."""
    if batch_size == 0:
        return [(0, n, bucket_size(n, buckets))]
    chunks, start = [], 0
    while start < n:
        remaining = n - start
        filled = [int(b) for b in buckets if b <= remaining]
        bucket = max(filled) if filled else bucket_size(remaining, buckets)
        count = min(bucket, remaining)
        chunks.append((start, count, bucket))
        start += count
    return chunks


def vehicle_keys(key, n: int):
    """Key of vehicle i: ``fold_in(key, i)``, independent of the batch it runs in."""
    return jax.vmap(lambda i: jax.random.fold_in(key, i))(np.arange(n, dtype=np.uint32))


def infer_vehicles(
    key,
    initial_particles: Sequence[VehicleState],
    observations: Sequence,
    energy_fn: EnergyFn,
    config: SMCConfig,
    variable_axes: Mapping[str, int] | None = None,
    shared=None,
    pad_values: Mapping[str, float] | None = None,
) -> InferenceResult:
    """Runs the inference for every vehicle of a frame in vmapped calls of bucket sizes.

    Args:
      key: PRNG key of the frame.
      initial_particles: one VehicleState per vehicle (s_0^1 of each).
      observations: one observation pytree per vehicle (same structure).
      energy_fn: ``energy_fn(state, obs) -> scalar``, hashable (a module-level function or one
        reused object: it is a static argument of jit).
      config: the SMC section.
      variable_axes: field name -> axis padded to ``config.point_buckets`` (for the energy's
        ``Observation``: :data:`OBSERVATION_VARIABLE_AXES`, with :data:`OBSERVATION_PAD_VALUES`).
      shared: an optional pytree passed to every vehicle unbatched (see module docs).
    Returns:
      InferenceResult with a leading vehicle axis, padding removed.
    """
    if len(initial_particles) != len(observations):
        raise ValueError("one initial particle per observation is needed")
    batched, n_vehicles = stack_padded(
        observations, variable_axes or {}, config.point_buckets, config.vehicle_buckets, pad_values
    )
    keys = vehicle_keys(key, n_vehicles)
    results = []
    for start, count, bucket in vehicle_chunks(
        n_vehicles, config.vehicle_buckets, config.vehicle_batch_size
    ):
        rows = np.concatenate([np.arange(start, start + count), np.full(bucket - count, start)])
        result = _infer_batch(
            keys[rows],
            stack_states([initial_particles[i] for i in rows], bucket),
            jax.tree_util.tree_map(lambda x, rows=rows: x[rows], batched),
            shared,
            energy_fn=energy_fn,
            config=config,
        )
        results.append(jax.tree_util.tree_map(lambda x, count=count: x[:count], result))
    if len(results) == 1:
        return results[0]
    return jax.tree_util.tree_map(lambda *parts: jax.numpy.concatenate(parts), *results)
