"""The relative-depth input channel: hand-computed maps, the network, augmentation, inference."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.cnn.tiny import SIZE, TINY
from vehrecon_jax.cnn.augment import augment_batch, gamma_batch, occlude_batch
from vehrecon_jax.cnn.depth_channel import (
    DEPTH_RANGE_M,
    depth_crops,
    depth_from_disparity,
    encode,
    relative_depth_crop,
)
from vehrecon_jax.cnn.infer import CNNPredictor
from vehrecon_jax.cnn.model import (
    MultiBranchCNN,
    init_variables,
    preprocess,
    with_input_channels,
)
from vehrecon_jax.errors import InputError

FB = 721.5 * 0.54  # f b of a KITTI-like rig, pixel metres


def test_depth_from_disparity_by_hand():
    d = np.array([[FB / 10.0, FB / 20.0], [0.0, np.nan]], np.float32)
    z = depth_from_disparity(d, FB)
    np.testing.assert_allclose(z[0], [10.0, 20.0], rtol=1e-6)
    assert np.isnan(z[1]).all()


def test_relative_depth_of_a_car_before_a_wall_by_hand():
    """A 40 x 20 box: its left 30 columns a car at 10 m, its right 10 columns a wall at 30 m,
    and a column of invalid disparity; the median depth is the car's, so the car reads 0, the
    wall +1 (clipped at 2.5 m behind), a pole at 8 m in front -0.8, invalid pixels 0. (Columns
    are constant, so the vertical resampling of the 20 rows onto 40 changes nothing.)"""
    z = np.full((40, 80), 30.0)
    z[:, 20:50] = 10.0  # the car fills columns 20..49
    z[:, 25] = np.nan  # no disparity on a textureless stripe
    z[:, 22] = 8.0  # a thin pole in front
    d = np.where(np.isfinite(z), FB / z, np.nan)
    box = (19.5, 9.5, 59.5, 29.5)  # pixels 20..59 x 10..29: 40 x 20 pixels
    # crop of 40 px across 40 columns: crop column c samples image column 20 + c exactly
    crop = relative_depth_crop(depth_from_disparity(d, FB), box, 40)
    assert crop.shape == (40, 40) and crop.dtype == np.float32
    rows = crop
    np.testing.assert_allclose(rows[:, 0], 0.0, atol=1e-6)  # car
    np.testing.assert_allclose(rows[:, 35], 1.0, atol=1e-6)  # wall, clipped
    np.testing.assert_allclose(rows[:, 2], (8.0 - 10.0) / DEPTH_RANGE_M, atol=1e-6)  # pole
    np.testing.assert_allclose(rows[:, 5], 0.0, atol=1e-6)  # invalid


def test_a_box_without_valid_disparity_gives_zeros():
    d = np.full((20, 20), np.nan, np.float32)
    out = depth_crops(d, [(2.0, 2.0, 12.0, 12.0)], 16, FB)
    assert out.shape == (1, 16, 16) and not out.any()
    assert depth_crops(d, np.zeros((0, 4)), 16, FB).shape == (0, 16, 16)


@given(st.floats(-3.0, 3.0))
@settings(max_examples=50, deadline=None)
def test_encoding_is_the_preprocessing_inverse_up_to_quantisation(value):
    code = encode(np.array([value]))
    assert code.dtype == np.uint8
    back = np.asarray(preprocess(np.full((1, 1, 1, 4), code[0] / 255.0), "centre"))[0, 0, 0, 3]
    assert abs(back - np.clip(value, -1, 1)) <= 1.0 / 255 + 1e-6


def test_a_widened_network_computes_the_rgb_network_to_rounding():
    variables = init_variables(TINY, jax.random.key(0), SIZE)
    wide = dataclasses.replace(TINY, input_channels=4)
    widened = with_input_channels(variables, TINY, 4)
    x = np.random.default_rng(0).random((2, SIZE, SIZE, 4)).astype(np.float32)
    a = MultiBranchCNN(TINY).apply(variables, x[..., :3])
    b = MultiBranchCNN(wide).apply(widened, x)
    # A zero-weight channel adds exact zeros, but XLA may sum a 4-channel convolution in another
    # order than a 3-channel one (seen on one CPU: 6 of 128 probabilities 1 ulp apart), so the
    # check is to float32 rounding; a channel that leaked would differ by orders more.
    np.testing.assert_allclose(
        np.asarray(a.viewpoint_probs), np.asarray(b.viewpoint_probs), rtol=1e-6, atol=0
    )
    np.testing.assert_allclose(np.asarray(a.heatmaps), np.asarray(b.heatmaps), rtol=1e-6, atol=1e-9)
    # and the new channel is live once its weights move
    kernel = widened["params"]["input_branch"]["block1_conv1"]["conv"]["kernel"]
    assert kernel.shape[2] == 4 and not np.asarray(kernel[:, :, 3]).any()
    with pytest.raises(ValueError, match="channels"):
        MultiBranchCNN(wide).apply(widened, x[..., :3])


def test_augmentation_keeps_depth_out_of_gamma_and_puts_occluders_in_front():
    rng = np.random.default_rng(1)
    images = rng.random((3, 8, 8, 4)).astype(np.float32)
    batch = {"images": images, "wireframe": np.zeros((3, 8, 8, 4), np.float32)}
    batch["keypoints"] = np.full((3, 2, 2), 0.5, np.float32)
    batch["keypoint_visible"] = np.ones((3, 2), bool)
    out = gamma_batch(batch, np.array([0.5, 1.0, 2.0]))
    np.testing.assert_array_equal(np.asarray(out["images"][..., 3]), images[..., 3])
    np.testing.assert_allclose(np.asarray(out["images"][0, ..., :3]), images[0, ..., :3] ** 0.5)
    colour = np.concatenate([rng.random((3, 3)), np.zeros((3, 1))], axis=1)
    hidden = occlude_batch(batch, np.full(3, 0.5), np.ones(3, bool), colour)
    np.testing.assert_array_equal(np.asarray(hidden["images"][:, :, :4, 3]), 0.0)
    np.testing.assert_array_equal(np.asarray(hidden["images"][:, :, 4:]), images[:, :, 4:])
    full = {k: jax.numpy.asarray(v) for k, v in batch.items()}
    full["viewpoint"] = jax.numpy.zeros(3)
    mirror = np.array([1, 0])
    assert augment_batch(full, jax.random.key(0), mirror)["images"].shape == (3, 8, 8, 4)


def test_a_depth_network_needs_the_disparity_and_gives_both_crops_its_channel():
    wide = dataclasses.replace(TINY, input_channels=4)
    variables = init_variables(wide, jax.random.key(1), SIZE)
    predictor = CNNPredictor(wide, variables, SIZE, {"type_names": list("abcdefg")})
    assert predictor.needs_disparity
    rng = np.random.default_rng(2)
    left = rng.integers(0, 255, (60, 90, 3), dtype=np.uint8)
    right = rng.integers(0, 255, (60, 90, 3), dtype=np.uint8)
    box_l, box_r = np.array([[10.0, 10.0, 50.0, 40.0]]), np.array([[5.0, 10.0, 45.0, 40.0]])
    with pytest.raises(InputError, match="disparity"):
        predictor.predict(left, right, box_l, box_r)
    disparity = rng.uniform(5, 40, (60, 90)).astype(np.float32)
    inputs = predictor.input_crops(left, box_l, disparity, FB)
    assert inputs.shape == (1, SIZE, SIZE, 4)
    expected = (depth_crops(disparity, box_l, SIZE, FB) + 1) / 2
    np.testing.assert_allclose(inputs[..., 3], expected, atol=1e-6)
    (prediction,) = predictor.predict(left, right, box_l, box_r, None, disparity, FB)
    assert np.isclose(prediction.viewpoint_probs.sum(), 1.0, atol=1e-5)
    rgb = CNNPredictor(TINY, init_variables(TINY, jax.random.key(1), SIZE), SIZE, {})
    assert not rgb.needs_disparity
    assert rgb.input_crops(left, box_l).shape == (1, SIZE, SIZE, 3)
