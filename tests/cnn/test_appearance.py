"""vehrecon_jax.cnn.appearance: the heatmap peaks the appearance verifier reads, by hand and by
property."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vehrecon_jax.cnn.appearance import (
    APPEARANCE_FEATURES,
    TOP_KEYPOINTS,
    appearance_features,
    prediction_appearance,
)


def _maps(peaks, size=5):
    """(C, size, size) maps, zero except map c's value peaks[c] at a pixel of its own."""
    maps = np.zeros((len(peaks), size, size))
    for c, value in enumerate(peaks):
        maps[c, c % size, (2 * c) % size] = value
    return maps


def test_by_hand():
    # 36 keypoint maps: ten peak at 0.9, 0.8, ..., 0.0 is the rest; the 8 largest are 0.9 x 4 and
    # 0.5 x 4 -> 0.7; the mean over 36 is (4 x 0.9 + 6 x 0.5) / 36
    keypoints = _maps([0.9] * 4 + [0.5] * 6 + [0.0] * 26)
    wireframe = _maps([0.2, 0.6, 0.4, 0.0])
    features = appearance_features(keypoints, wireframe)
    assert features.dtype == np.float64 and features.shape == (len(APPEARANCE_FEATURES),)
    np.testing.assert_allclose(features, [0.7, (3.6 + 3.0) / 36, 0.6, 0.3], atol=1e-12)


def test_only_the_left_crop_is_read():
    left_kp, left_wf = _maps([0.8] * 36), _maps([0.5] * 4)
    pair_kp = np.stack([left_kp, _maps([0.1] * 36)])
    pair_wf = np.stack([left_wf, _maps([1.0] * 4)])
    np.testing.assert_array_equal(
        appearance_features(pair_kp, pair_wf), appearance_features(left_kp, left_wf)
    )


def test_reads_a_prediction():
    class Prediction:
        keypoint_heatmaps = np.stack([_maps([0.3] * 36)] * 2).astype(np.float32)
        wireframe_heatmaps = np.stack([_maps([0.25] * 4)] * 2).astype(np.float32)

    np.testing.assert_allclose(prediction_appearance(Prediction), [0.3, 0.3, 0.25, 0.25], 1e-6)


@pytest.mark.parametrize(
    ("keypoints", "wireframe", "message"),
    [
        (np.zeros((5, 5)), np.zeros((4, 5, 5)), "keypoint_heatmaps"),
        (np.zeros((0, 5, 5)), np.zeros((4, 5, 5)), "keypoint_heatmaps"),
        (np.zeros((36, 5, 5)), np.full((4, 5, 5), np.nan), "non-finite"),
    ],
)
def test_bad_maps_are_refused(keypoints, wireframe, message):
    with pytest.raises(ValueError, match=message):
        appearance_features(keypoints, wireframe)


_unit = st.floats(0.0, 1.0, allow_nan=False, width=32)


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float32,
        st.tuples(st.integers(1, 40), st.integers(1, 6), st.integers(1, 6)),
        elements=_unit,
    ),
    hnp.arrays(np.float32, (4, 3, 3), elements=_unit),
    st.randoms(use_true_random=False),
)
def test_properties(keypoints, wireframe, rnd):
    top, mean, wf_max, wf_mean = appearance_features(keypoints, wireframe)
    peaks = keypoints.reshape(len(keypoints), -1).max(axis=1).astype(np.float64)
    # in [0, 1]; the top-8 mean bounds the all-maps mean from above and equals it with <= 8 maps
    assert 0.0 <= mean <= top <= 1.0 and 0.0 <= wf_mean <= wf_max <= 1.0
    if len(peaks) <= TOP_KEYPOINTS:
        assert top == pytest.approx(mean)
    assert top == pytest.approx(np.sort(peaks)[-TOP_KEYPOINTS:].mean())
    # the maps' order and where a peak lies do not matter
    order = list(range(len(keypoints)))
    rnd.shuffle(order)
    shuffled = keypoints[order][:, ::-1, :]
    np.testing.assert_allclose(
        appearance_features(shuffled, wireframe[::-1]), [top, mean, wf_max, wf_mean], atol=1e-12
    )
