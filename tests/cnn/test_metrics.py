from __future__ import annotations

import numpy as np

from vehrecon_jax.cnn.metrics import (
    Accumulator,
    angular_error,
    heatmap_peaks,
    pck_counts,
    topk_hits,
)


def test_heatmap_peaks_and_pck():
    maps = np.zeros((1, 10, 20, 2))
    maps[0, 3, 7, 0] = 1.0
    maps[0, 9, 0, 1] = 1.0
    peaks = heatmap_peaks(maps)
    np.testing.assert_allclose(peaks[0], [[7.5 / 20, 3.5 / 10], [0.5 / 20, 9.5 / 10]])
    truth = peaks.copy()
    truth[0, 1, 0] += 0.11  # 0.11 of a box 100 px wide = 11 px > 0.1 * 100
    correct, total = pck_counts(peaks, truth, np.ones((1, 2), bool), np.array([[100.0, 50.0]]))
    assert (correct, total) == (1, 2)
    correct, total = pck_counts(peaks, truth, np.array([[True, False]]), np.array([[100.0, 50]]))
    assert (correct, total) == (1, 1)


def test_angular_error_wraps():
    np.testing.assert_allclose(angular_error(np.deg2rad(359.0), np.deg2rad(1.0)), np.deg2rad(2))
    np.testing.assert_allclose(angular_error(0.0, np.pi), np.pi)


def test_topk_and_accumulator():
    probs = np.array([[0.5, 0.3, 0.2], [0.1, 0.2, 0.7]])
    assert list(topk_hits(probs, [1, 1], 1)) == [False, False]
    assert list(topk_hits(probs, [1, 1], 2)) == [True, True]
    acc = Accumulator()
    heat = np.zeros((2, 8, 8, 1))
    heat[:, 2, 2, 0] = 1
    batch = {
        "keypoints": np.full((2, 1, 2), 2.5 / 8),
        "keypoint_visible": np.ones((2, 1), bool),
        "box_wh": np.full((2, 2), 40.0),
        "viewpoint": np.deg2rad([10.0, 100.0]),
        "type": np.array([0, 1]),
    }
    acc.add(heat, np.deg2rad([30.0, 160.0]), probs[:, :3], batch)
    r = acc.result()
    assert r["keypoint_pck_0_1"] == 1.0 and r["n_crops"] == 2
    assert r["viewpoint_acc_22_5"] == 0.5 and r["viewpoint_acc_45"] == 0.5
    assert (r["type_top1"], r["type_top2"], r["type_top3"]) == (0.5, 1.0, 1.0)


def test_crops_of_an_unknown_type_are_not_scored_for_type():
    acc = Accumulator()
    batch = {
        "keypoints": np.full((3, 1, 2), 0.5),
        "keypoint_visible": np.zeros((3, 1), bool),
        "box_wh": np.full((3, 2), 40.0),
        "viewpoint": np.zeros(3),
        "type": np.array([0, -1, 1]),
    }
    probs = np.array([[0.9, 0.1], [0.2, 0.8], [0.6, 0.4]])
    acc.add(np.zeros((3, 8, 8, 1)), np.zeros(3), probs, batch)
    r = acc.result()
    assert r["n_crops"] == 3 and r["viewpoint_acc_22_5"] == 1.0
    assert (r["type_top1"], r["type_top2"]) == (0.5, 1.0)  # of the two typed crops


def test_front_back_counts_errors_beyond_157_5_degrees_only():
    acc = Accumulator()
    n = 4
    batch = {
        "keypoints": np.full((n, 1, 2), 0.5),
        "keypoint_visible": np.zeros((n, 1), bool),
        "box_wh": np.full((n, 2), 40.0),
        "viewpoint": np.deg2rad([0.0, 0.0, 350.0, 90.0]),
        "type": np.zeros(n, int),
    }
    # errors 180, 157 (not beyond), 170 (across 0/360), 0 degrees
    acc.add(np.zeros((n, 8, 8, 1)), np.deg2rad([180.0, 157.0, 160.0, 90.0]), np.ones((n, 1)), batch)
    assert acc.result()["viewpoint_front_back"] == 0.5
