"""vmap over vehicles: equals per-vehicle runs, pads to buckets, compiles once per bucket."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vehrecon_jax.config import SMCConfig
from vehrecon_jax.inference.batching import (
    OBSERVATION_PAD_VALUES,
    OBSERVATION_VARIABLE_AXES,
    bucket_size,
    infer_vehicles,
    stack_padded,
    vehicle_chunks,
    vehicle_keys,
)
from vehrecon_jax.inference.estimate import infer_vehicle
from vehrecon_jax.state import VehicleState

CONFIG = dataclasses.replace(SMCConfig(), point_buckets=(64, 128), vehicle_buckets=(2, 4))
AXES = {"points": 0, "mask": 0}
TRACES = {"count": 0}


def cloud(state, obs):
    """Mean squared distance of the vehicle's valid points to t, a heading and a shape term."""
    mask = obs["mask"].astype(jnp.float32)
    distance = jnp.sum((obs["points"] - state.translation) ** 2, axis=-1)
    mean = jnp.sum(mask * distance) / jnp.maximum(jnp.sum(mask), 1.0)
    return (
        mean / 0.05
        + (1 - jnp.cos(state.heading - obs["heading"])) / 0.01
        + jnp.sum((state.shape - obs["shape"]) ** 2)
    )


def counted_cloud(state, obs):
    """:func:`cloud` under another name: a jit cache of its own for the compilation count."""
    TRACES["count"] += 1
    return cloud(state, obs)


def observation(i, n_points):
    rng = np.random.default_rng(i)
    centre = np.array([10.0 + 3 * i, -2.0 + i], np.float32)
    return {
        "points": (centre + 0.2 * rng.normal(size=(n_points, 2))).astype(np.float32),
        "mask": np.ones(n_points, bool),
        "heading": np.float32(-3.0 + 1.1 * i),
        "shape": rng.normal(size=3).astype(np.float32),
    }


def initial(i):
    return VehicleState.create([10.5 + 3 * i, -2.4 + i], 0.0, np.zeros(3))


def test_bucket_sizes():
    assert [bucket_size(n, (64, 128)) for n in (1, 64, 65, 128, 129, 300)] == [
        64,
        64,
        128,
        128,
        256,
        384,
    ]


def test_stack_padded_pads_variable_fields_and_repeats_the_first_vehicle():
    obs = [observation(0, 30), observation(1, 70), observation(2, 5)]
    batched, n = stack_padded(obs, AXES, (64, 128), (2, 4))
    assert n == 3
    assert batched["points"].shape == (4, 128, 2) and batched["mask"].shape == (4, 128)
    assert batched["mask"].sum(1).tolist() == [30, 70, 5, 30]
    np.testing.assert_array_equal(batched["points"][3], batched["points"][0])
    np.testing.assert_array_equal(batched["points"][1, :70], obs[1]["points"])
    assert not batched["points"][2, 5:].any()
    with pytest.raises(ValueError, match="points"):
        stack_padded(obs, {"mask": 0}, (64,), (4,))
    sigma = [
        {"point_sigma": np.full(3, 0.2), "point_mask": np.ones(3, bool)},
        {"point_sigma": np.full(5, 0.2), "point_mask": np.ones(5, bool)},
    ]
    padded, _ = stack_padded(sigma, OBSERVATION_VARIABLE_AXES, (8,), (2,), OBSERVATION_PAD_VALUES)
    np.testing.assert_array_equal(padded["point_sigma"][0], [0.2] * 3 + [1.0] * 5)


def test_vmap_over_vehicles_equals_per_vehicle_runs():
    # 64 points each: only the vehicle count is padded (3 -> 4), so one per-vehicle compilation
    # serves all three; padding of points is checked in the compilation test below.
    obs = [observation(i, 64) for i in range(3)]
    inits = [initial(i) for i in range(3)]
    key = jax.random.key(9)
    batch = infer_vehicles(key, inits, obs, cloud, CONFIG, AXES)
    assert batch.estimate.translation.shape == (3, 2)
    single = jax.jit(infer_vehicle, static_argnames=("energy_fn", "config"))
    keys = vehicle_keys(key, 3)
    for i in range(3):
        alone = single(keys[i], inits[i], cloud, obs[i], CONFIG)  # unpadded observation
        for got, want in zip(
            jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda x, i=i: x[i], batch)),
            jax.tree_util.tree_leaves(alone),
            strict=True,
        ):
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=2e-5, atol=2e-5)
        error = np.linalg.norm(np.asarray(batch.estimate.translation[i]) - obs[i]["points"].mean(0))
        assert error < 0.2


def test_one_compilation_per_bucket_and_results_independent_of_the_batch():
    key = jax.random.key(1)
    TRACES["count"] = 0
    first = infer_vehicles(
        key,
        [initial(0), initial(1)],
        [observation(0, 30), observation(1, 50)],
        counted_cloud,
        CONFIG,
        AXES,
    )
    traces_per_compilation = TRACES["count"]
    assert traces_per_compilation > 0
    # Other point and vehicle counts in the same buckets (64 points, 2 vehicles): cached.
    infer_vehicles(
        key,
        [initial(0), initial(3)],
        [observation(0, 60), observation(3, 10)],
        counted_cloud,
        CONFIG,
        AXES,
    )
    infer_vehicles(key, [initial(2)], [observation(2, 64)], counted_cloud, CONFIG, AXES)
    assert TRACES["count"] == traces_per_compilation
    # A new bucket (128 points) compiles once more.
    third = infer_vehicles(
        key,
        [initial(0), initial(1), initial(2)],
        [observation(0, 30), observation(1, 50), observation(2, 100)],
        counted_cloud,
        CONFIG,
        AXES,
    )
    assert TRACES["count"] == 2 * traces_per_compilation
    # Vehicle i's key is fold_in(key, i): the same vehicle gives the same result in either batch
    # (padding only adds masked zeros, which change the sum's rounding at most).
    for i in range(2):
        np.testing.assert_allclose(
            np.asarray(first.estimate.translation[i]),
            np.asarray(third.estimate.translation[i]),
            atol=1e-5,
        )


def test_refinement_through_the_batch_never_worsens_the_sampled_result():
    config = dataclasses.replace(CONFIG, refine=True, refine_steps=30, refine_learning_rate=0.02)
    result = infer_vehicles(
        jax.random.key(2),
        [initial(0), initial(1)],
        [observation(0, 30), observation(1, 50)],
        cloud,
        config,
        AXES,
    )
    assert np.all(np.asarray(result.energy) <= np.asarray(result.sampled_energy))
    assert np.all(np.asarray(result.energy) < np.asarray(result.sampled_energy) - 1e-3)
    np.testing.assert_array_equal(
        np.asarray(result.energy), np.asarray(result.seed_energies).min(axis=1)
    )


def test_shared_arguments_are_passed_unbatched():
    def with_shared(state, obs):
        observation_, offset = obs
        return cloud(state._replace(translation=state.translation - offset), observation_)

    offset = jnp.array([0.5, -0.5])
    result = infer_vehicles(
        jax.random.key(3),
        [initial(0)],
        [observation(0, 30)],
        with_shared,
        CONFIG,
        AXES,
        shared=offset,
    )
    expected = observation(0, 30)["points"].mean(0) + np.asarray(offset)
    assert np.linalg.norm(np.asarray(result.estimate.translation[0]) - expected) < 0.2


def test_grouped_vehicles_equal_one_vmap():
    """``vehicle_batch_size`` (lax.map over vmapped groups) changes memory, not results."""
    obs = [observation(i, 64) for i in range(4)]
    inits = [initial(i) for i in range(4)]
    together = infer_vehicles(jax.random.key(4), inits, obs, cloud, CONFIG, AXES)
    grouped_config = dataclasses.replace(CONFIG, vehicle_batch_size=2)
    grouped = infer_vehicles(jax.random.key(4), inits, obs, cloud, grouped_config, AXES)
    for a, b in zip(
        jax.tree_util.tree_leaves(together), jax.tree_util.tree_leaves(grouped), strict=True
    ):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-5, atol=2e-5)


@pytest.mark.parametrize(
    ("n", "buckets", "batch_size", "plan"),
    [
        (5, (1, 2, 4, 8), 4, [(0, 4, 4), (4, 1, 1)]),
        (7, (1, 2, 4, 8), 4, [(0, 4, 4), (4, 2, 2), (6, 1, 1)]),
        (12, (1, 2, 4, 8), 4, [(0, 8, 8), (8, 4, 4)]),
        (20, (1, 2, 4, 8), 4, [(0, 8, 8), (8, 8, 8), (16, 4, 4)]),
        (3, (2, 4), 4, [(0, 2, 2), (2, 1, 2)]),
        (1, (2, 4), 4, [(0, 1, 2)]),
        (5, (1, 2, 4, 8), 0, [(0, 5, 8)]),
    ],
)
def test_vehicle_chunks_take_the_largest_bucket_that_the_vehicles_fill(
    n, buckets, batch_size, plan
):
    assert vehicle_chunks(n, buckets, batch_size) == plan
    covered = [i for start, count, _ in plan for i in range(start, start + count)]
    assert covered == list(range(n))


def test_five_vehicles_in_calls_of_four_and_one_equal_one_padded_call():
    """4 + 1 instead of 8 (3 of them padding): the same result for every vehicle."""
    config = dataclasses.replace(CONFIG, vehicle_buckets=(1, 2, 4, 8))
    obs = [observation(i, 30 + 7 * i) for i in range(5)]
    inits = [initial(i) for i in range(5)]
    chunked = infer_vehicles(jax.random.key(5), inits, obs, cloud, config, AXES)
    padded_config = dataclasses.replace(config, vehicle_batch_size=0)
    padded = infer_vehicles(jax.random.key(5), inits, obs, cloud, padded_config, AXES)
    assert chunked.estimate.translation.shape == (5, 2)
    for a, b in zip(
        jax.tree_util.tree_leaves(chunked), jax.tree_util.tree_leaves(padded), strict=True
    ):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-5, atol=2e-5)
