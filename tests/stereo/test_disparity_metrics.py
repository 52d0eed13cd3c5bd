from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.errors import InputError
from vehrecon_jax.stereo.disparity_metrics import d1_error, interpolate_background


def test_perfect_estimate_scores_zero():
    truth = np.linspace(5, 80, 200).reshape(10, 20).astype(np.float32)
    score = d1_error(truth, truth)
    assert score.d1_all == 0 and score.d1_valid == 0 and score.density == 100
    assert score.mean_abs_error_px == 0


def test_d1_needs_both_3px_and_5_percent():
    truth = np.array([[10.0, 10.0, 100.0, 100.0]])
    estimate = np.array([[13.5, 12.0, 104.0, 106.0]])
    # 3.5 px > 3 and > 0.5: bad; 2 px: good; 4 px > 3 but < 5 px: good; 6 px: bad
    assert d1_error(estimate, truth).d1_all == pytest.approx(50.0)


def test_interpolation_fills_gaps_with_the_farther_neighbour():
    row = np.array([[np.nan, 20.0, np.nan, np.nan, 10.0, 0.0, np.nan]])
    filled = interpolate_background(row)
    np.testing.assert_array_equal(filled, [[20.0, 20.0, 10.0, 10.0, 10.0, 10.0, 10.0]])
    assert np.isnan(interpolate_background(np.full((2, 3), np.nan))).all()


def test_density_and_invalid_pixels_in_d1_all():
    truth = np.full((1, 10), 50.0)
    estimate = truth.copy()
    estimate[0, 3:5] = np.nan  # filled from neighbours (50): still correct
    score = d1_error(estimate, truth)
    assert score.density == pytest.approx(80.0)
    assert score.d1_all == 0.0
    empty = d1_error(np.full((1, 10), np.nan), truth)  # nothing to fill from: all bad
    assert empty.d1_all == 100.0 and empty.density == 0.0


@given(st.floats(0.0, 2.9), st.floats(3.01, 50.0))
def test_threshold_property(small, large):
    truth = np.full((1, 2), 20.0)  # 5 % = 1 px, so 3 px decides
    estimate = np.array([[20.0 + small, 20.0 + large]])
    assert d1_error(estimate, truth).d1_all == pytest.approx(50.0)


def test_errors():
    with pytest.raises(InputError, match="differs"):
        d1_error(np.ones((2, 2)), np.ones((2, 3)))
    with pytest.raises(InputError, match="no valid pixel"):
        d1_error(np.ones((2, 2)), np.zeros((2, 2)))


def test_vehicle_disparity_errors_by_hand():
    from vehrecon_jax.stereo.disparity_metrics import disparity_sigma_px, vehicle_disparity_errors

    truth = np.full((4, 6), 10.0)
    estimate = truth.copy()
    instances = np.zeros((4, 6), dtype=np.uint8)
    instances[:, :2] = 1  # 8 pixels, estimate 0.5 too small
    estimate[:, :2] -= 0.5
    instances[:, 2:4] = 2  # 8 pixels, one of them invalid in the estimate, the rest +1
    estimate[:, 2:4] += 1.0
    estimate[0, 2] = np.nan
    estimate[:, 4:] = 99.0  # background: never counted
    result = vehicle_disparity_errors(estimate, truth, instances, min_pixels=7)
    assert result.errors.shape == (15,)
    np.testing.assert_allclose(np.sort(result.errors), [-0.5] * 8 + [1.0] * 7)
    np.testing.assert_allclose(result.vehicle_bias, [-0.5, 1.0])
    np.testing.assert_allclose(result.vehicle_disparity, [10.0, 10.0])
    # vehicle 2 has 7 valid pixels: below min_pixels=8 it has no bias of its own
    assert vehicle_disparity_errors(estimate, truth, instances, min_pixels=8).vehicle_bias.size == 1
    # 68.27 % of |e|: 8 of 15 values are 0.5, so the percentile lies among the 1.0s
    assert disparity_sigma_px(result.errors) == pytest.approx(1.0)
    assert disparity_sigma_px(np.array([0.1, -0.2, 0.3, -0.4])) == pytest.approx(
        np.percentile([0.1, 0.2, 0.3, 0.4], 68.27)
    )
    with pytest.raises(InputError, match="differs"):
        vehicle_disparity_errors(estimate, truth, instances[:, :5])
    with pytest.raises(InputError, match="no vehicle pixel"):
        disparity_sigma_px(np.zeros(0))
