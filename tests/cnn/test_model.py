from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.cnn.tiny import SIZE, TINY
from vehrecon_jax.cnn.model import (
    VGG19_WIDTHS,
    Architecture,
    MultiBranchCNN,
    architecture,
    average_viewpoint_levels,
    init_variables,
    most_likely_viewpoint,
    viewpoint_bin,
)


@pytest.fixture(scope="module")
def outputs():
    variables = init_variables(TINY, jax.random.key(0), SIZE)
    images = jax.random.uniform(jax.random.key(1), (3, SIZE, SIZE, 3))
    return jax.jit(lambda v, x: MultiBranchCNN(TINY).apply(v, x, train=False))(variables, images)


def test_output_shapes(outputs):
    assert outputs.heatmaps.shape == (3, SIZE, SIZE, 36 + 4)
    assert outputs.heatmap_logits.shape == outputs.heatmaps.shape
    assert [x.shape for x in outputs.viewpoint_level_logits] == [(3, 8), (3, 16), (3, 32), (3, 64)]
    assert outputs.viewpoint_probs.shape == (3, 64)
    assert outputs.type_probs.shape == (3, 7)


def test_output_ranges(outputs):
    assert float(outputs.heatmaps.min()) >= 0.0 and float(outputs.heatmaps.max()) <= 1.0
    np.testing.assert_allclose(np.sum(outputs.viewpoint_probs, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.sum(outputs.type_probs, axis=-1), 1.0, atol=1e-5)
    assert float(outputs.viewpoint_probs.min()) >= 0.0


def test_crop_size_must_be_multiple_of_16():
    with pytest.raises(ValueError, match="divisible by 16"):
        jax.eval_shape(
            lambda: MultiBranchCNN(TINY).init(jax.random.key(0), jnp.zeros((1, 40, 40, 3)))
        )


def test_init_is_he_normal_and_deterministic():
    a = init_variables(TINY, jax.random.key(3), SIZE)
    b = init_variables(TINY, jax.random.key(3), SIZE)
    c = init_variables(TINY, jax.random.key(4), SIZE)
    ka = np.asarray(a["params"]["input_branch"]["block3_conv1"]["conv"]["kernel"])
    np.testing.assert_array_equal(ka, b["params"]["input_branch"]["block3_conv1"]["conv"]["kernel"])
    assert not np.array_equal(ka, c["params"]["input_branch"]["block3_conv1"]["conv"]["kernel"])
    fan_in = 3 * 3 * 4
    assert abs(ka.std() / np.sqrt(2 / fan_in) - 1) < 0.3
    assert np.all(np.asarray(a["batch_stats"]["input_branch"]["block1_conv1"]["bn"]["var"]) == 1)


def test_vgg19_input_branch_has_vgg19_layout():
    arch = architecture("vgg19", 36, 7)
    shapes = jax.eval_shape(
        lambda: MultiBranchCNN(arch).init(jax.random.key(0), jnp.zeros((1, 224, 224, 3)))
    )
    branch = shapes["params"]["input_branch"]
    convs = [(k, v["conv"]["kernel"].shape) for k, v in branch.items()]
    assert len(convs) == 16
    assert branch["block1_conv1"]["conv"]["kernel"].shape == (3, 3, 3, 64)
    assert branch["block5_conv4"]["conv"]["kernel"].shape == (3, 3, 512, 512)
    assert {s[-1] for _, s in convs} == set(VGG19_WIDTHS)


def test_vgg19_feature_map_is_14x14():
    from vehrecon_jax.cnn.model import InputBranch

    arch = architecture("vgg19", 36, 7)
    x = jax.ShapeDtypeStruct((1, 224, 224, 3), jnp.float32)
    shapes = jax.eval_shape(
        lambda x: InputBranch(arch).init_with_output(jax.random.key(0), x, False)[0], x
    )
    features, skips = shapes
    assert features.shape == (1, 14, 14, 512)
    assert [s.shape[1] for s in skips] == [224, 112, 56, 28]


@given(st.integers(0, 10_000), st.sampled_from([(8, 16, 32, 64), (4, 36), (72,), (2, 6, 18)]))
def test_averaged_viewpoint_distribution_sums_to_one(seed, levels):
    rng = np.random.default_rng(seed)
    probs = [rng.dirichlet(np.ones(n) * 0.3, size=5) for n in levels]
    fine = np.asarray(average_viewpoint_levels([jnp.asarray(p) for p in probs], levels[-1]))
    assert fine.shape == (5, levels[-1])
    np.testing.assert_allclose(fine.sum(axis=-1), 1.0, atol=1e-5)
    assert fine.min() >= 0


def test_averaging_respects_nesting():
    # Every level certain about the bin containing 100 degrees -> that fine bin wins.
    levels = (8, 16, 32, 64)
    angle = np.deg2rad(100.0)
    probs = [jax.nn.one_hot(viewpoint_bin(angle, n), n)[None] for n in levels]
    fine = average_viewpoint_levels(probs, 64)
    b = int(viewpoint_bin(angle, 64))
    assert int(jnp.argmax(fine[0])) == b
    # The fine bin holds the whole finest-level mass plus shares of the coarser ones.
    expected = (1 + 1 / 2 + 1 / 4 + 1 / 8) / 4
    np.testing.assert_allclose(float(fine[0, b]), expected, rtol=1e-6)
    mode = float(most_likely_viewpoint(fine)[0])
    assert abs(mode - angle) <= np.pi / 64


@given(st.floats(-20.0, 20.0, allow_nan=False))
def test_viewpoint_bins_nest(angle):
    fine = int(viewpoint_bin(angle, 64))
    for n in (8, 16, 32):
        assert int(viewpoint_bin(angle, n)) == fine // (64 // n)


def test_architecture_rejects_non_nested_levels():
    with pytest.raises(ValueError, match="divide"):
        Architecture(viewpoint_levels=(8, 12))
